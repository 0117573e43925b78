"""The report's figures (PNG beside ``report.md``, ``ftlog analyze --figures``).

- ``force.png``: |F_ext| over the session with the on/off levels, each event shaded and
  numbered (a long session is drawn as its min–max envelope per pixel column);
- ``events.png``: per event (up to 12) its force profile, |F| and the three components;
- ``points.png``: per event (every one) its point and the lines of action of its frames in
  the link's frame (its likeliest link's when it is not localized), the link's shapes
  behind them, in two projections (x–y and x–z);
- ``residual.png``: the collision-free external force per axis against the noise model
  (a normal of the measured robust σ);
- ``errors.png`` (with ground truth): position error against the contact's distance from
  the sensor and against its force (as the paper's Figs. 13–14).

matplotlib is imported here only (the ``plot`` extra), never by the analysis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.rnea import link_poses
from ftlog.engine.result import Analysis, EventResult
from ftlog.errors import ExportError
from ftlog.export.atomic import atomic_path

__all__ = ["COLUMNS", "MAX_EVENTS", "NAMES", "figures"]

F64 = NDArray[np.float64]
MAX_EVENTS = 12
COLUMNS = 4000  # envelope columns of the session plot


def _plt() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ExportError("figures need matplotlib: pip install 'ftlog[plot]'") from None
    return plt


def _envelope(t: F64, y: F64, cols: int = COLUMNS) -> tuple[F64, F64, F64]:
    """Per column of ``cols``: its time, min and max of ``y`` (a long series in few points)."""
    if len(y) <= 2 * cols:
        return t, y, y
    k = len(y) // cols
    n = k * cols
    yy = y[:n].reshape(cols, k)
    return t[:n:k], yy.min(axis=1), yy.max(axis=1)


def _force(a: Analysis, plt: Any) -> Any:
    t = (a.timeline.frames.t_ns - a.timeline.frames.t_ns[0]) * 1e-9
    tt, lo, hi = _envelope(t, a.detection.magnitude)
    fig, ax = plt.subplots(figsize=(11, 3.2))
    ax.fill_between(tt, lo, hi, color="0.3", lw=0.5, step="mid")
    ax.axhline(
        a.detection.thresholds.on_n,
        color="tab:red",
        lw=0.8,
        label=f"on {a.detection.thresholds.on_n:.3g} N",
    )
    ax.axhline(a.detection.thresholds.off_n, color="tab:orange", lw=0.8, ls="--", label="off")
    top = float(np.max(hi)) if len(hi) else 1.0
    for e in a.localization.events:
        t0, t1 = t[e.event.start], t[e.event.end - 1]
        ax.axvspan(t0, t1, color="tab:blue", alpha=0.2, lw=0)
        ax.text((t0 + t1) / 2, top * 1.02, str(e.event_id), ha="center", va="bottom", fontsize=7)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|F_ext| (N)")
    ax.set_title("External force, thresholds and events")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def _events(a: Analysis, plt: Any) -> Any:
    evs = a.localization.events[:MAX_EVENTS]
    n = max(1, len(evs))
    cols = min(4, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for ax in axes.flat[len(evs) :]:
        ax.set_visible(False)
    t_all = a.timeline.frames.t_ns
    for ax, e in zip(axes.flat, evs, strict=False):
        sl = slice(e.event.start, e.event.end)
        t = (t_all[sl] - t_all[e.event.start]) * 1e-9
        f = a.compensation.external[sl, :3]
        ax.plot(t, np.linalg.norm(f, axis=1), color="k", lw=1.0, label="|F|")
        for i, c in enumerate("xyz"):
            ax.plot(t, f[:, i], lw=0.7, label=f"F{c}")
        ax.set_title(f"event {e.event_id}: {e.loc.link or 'unlocalized'}", fontsize=8)
        ax.set_xlabel("s from start", fontsize=7)
        ax.tick_params(labelsize=7)
    if evs:
        axes.flat[0].legend(fontsize=6)
    fig.suptitle("Force profile of each event (sensor frame, N)", fontsize=9)
    fig.tight_layout()
    return fig


def _panel_link(e: EventResult) -> str | None:
    """The link whose frame an event's panel is drawn in: the chosen one, else that of its
    likeliest hypothesis (None: the sensor's frame)."""
    if e.loc.link:
        return e.loc.link
    hyps = e.loc.hypotheses
    return max(hyps, key=lambda h: h.share).link if hyps else None


def _lines_in_link(a: Analysis, e: EventResult, link: str | None) -> tuple[F64, F64]:
    """The lines of action of up to 20 of the event's frames (those of at least 30 % of its
    peak force) in ``link``'s frame (the sensor's for None): the point of each nearest the
    sensor origin, F × M / |F|², (L, 3), and the force's direction (L, 3)."""
    sl = slice(e.event.start, e.event.end)
    f, m = a.compensation.external[sl, :3], a.compensation.external[sl, 3:]
    fn = np.linalg.norm(f, axis=1)
    ok = np.isfinite(fn) & (fn > 0)
    use = np.flatnonzero(ok & (fn >= 0.3 * np.max(fn, initial=0.0, where=ok)))
    use = use[:: max(1, len(use) // 20)]
    if link is not None and link in a.robot.model.link_body():
        r, p = link_poses(a.robot.model, a.timeline.frames.q[sl][use], [link])[link]
    else:
        r, p = np.broadcast_to(np.eye(3), (len(use), 3, 3)), np.zeros((len(use), 3))
    foot = np.cross(f[use], m[use]) / (fn[use] ** 2)[:, None]
    good = np.isfinite(r).all(axis=(1, 2))
    foot_l = np.einsum("nji,nj->ni", r[good], (foot - p)[good])
    dir_l = np.einsum("nji,nj->ni", r[good], (f[use] / fn[use][:, None])[good])
    return foot_l, dir_l


def _nearest_to_lines(foot: F64, d: F64) -> F64:
    """The point nearest (least squares) lines through ``foot`` (L, 3) along unit ``d``
    (L, 3); their mean foot when they are parallel."""
    if not len(foot):
        return np.zeros(3)
    proj = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    a, b = proj.sum(axis=0), np.einsum("nij,nj->i", proj, foot)
    if np.linalg.cond(a) > 1e6:
        return foot.mean(axis=0)  # type: ignore[no-any-return]
    return np.linalg.solve(a, b)


def _points(a: Analysis, plt: Any) -> Any:
    """Every event, in the frame of its link (its likeliest one when it is not localized):
    the link's shapes in grey behind the lines of action of its frames and its point."""
    from matplotlib.collections import PolyCollection

    evs = a.localization.events
    n = max(1, len(evs))
    cols = min(n, 6 if n <= 48 else 12)
    rows = -(-n // cols)
    size = 2.6 if n <= 6 else (2.2 if n <= 48 else 1.6)
    fig, axes = plt.subplots(2 * rows, cols, figsize=(size * cols, size * 2 * rows), squeeze=False)
    for k in range(len(evs), rows * cols):
        for row in (0, 1):
            axes[2 * (k // cols) + row, k % cols].set_visible(False)
    span = 0.1
    for k, e in enumerate(evs):
        link = _panel_link(e)
        foot_l, dir_l = _lines_in_link(a, e, link)
        hyp = max(e.loc.hypotheses, key=lambda h: h.share) if e.loc.hypotheses else None
        pt = e.loc.p_link if e.loc.localized else (hyp.p_link if hyp is not None else None)
        if pt is None or not np.isfinite(pt).all():
            pt = _nearest_to_lines(foot_l, dir_l)
        mesh = a.robot.surfaces.surface(link) if a.robot.surfaces is not None and link else None
        for row, (i, j) in enumerate(((0, 1), (0, 2))):
            ax = axes[2 * (k // cols) + row, k % cols]
            if mesh is not None:  # the link's shapes, seen along the third axis
                ax.add_collection(
                    PolyCollection(
                        list(mesh.tri[:, :, [i, j]]), facecolor="0.82", edgecolor="none", zorder=0
                    )
                )
            for o, d in zip(foot_l, dir_l, strict=True):
                lam = (pt - o) @ d
                seg = np.array([o + (lam - span) * d, o + (lam + span) * d])
                ax.plot(seg[:, i], seg[:, j], color="tab:blue", lw=0.5, alpha=0.6, zorder=1)
            if e.loc.localized:
                ax.plot(pt[i], pt[j], "o", color="tab:red", ms=4, zorder=2)
            elif hyp is not None:
                ax.plot(pt[i], pt[j], "o", mfc="none", color="tab:red", ms=4, zorder=2)
            ax.set_xlim(pt[i] - span, pt[i] + span)
            ax.set_ylim(pt[j] - span, pt[j] + span)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            ax.set_xlabel("xyz"[i] + " (m)", fontsize=7)
            ax.set_ylabel("xyz"[j] + " (m)", fontsize=7)
            if row == 0:
                where = link or "sensor frame"
                what = "" if e.loc.localized else " (not localized)"
                ax.set_title(f"event {e.event_id}: {where}{what}", fontsize=7)
    if not evs:
        axes[0, 0].text(0.5, 0.5, "no event", ha="center")
    fig.suptitle(
        "Lines of action and point of each event in its link's frame (grey: the link's shapes;"
        " a hollow point: the likeliest, not localized)",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def _residual(a: Analysis, plt: Any) -> Any:
    free = a.timeline.frames.valid & ~a.detection.in_contact
    idx = np.flatnonzero(free)[:: max(1, int(free.sum()) // 200_000)]
    f = a.compensation.external[idx, :3]
    f = f - np.median(f, axis=0)
    fig, axes = plt.subplots(1, 3, figsize=(10, 2.8), sharey=True)
    for i, ax in enumerate(axes):
        x = f[:, i]
        s = 1.4826 * float(np.median(np.abs(x))) or 1e-9
        ax.hist(x, bins=80, range=(-6 * s, 6 * s), density=True, color="0.5")
        g = np.linspace(-6 * s, 6 * s, 200)
        ax.plot(g, np.exp(-0.5 * (g / s) ** 2) / (s * np.sqrt(2 * np.pi)), color="tab:red")
        ax.set_yscale("log")
        ax.set_xlabel(f"F{'xyz'[i]} residual (N), σ {s:.3g}", fontsize=8)
    fig.suptitle("Collision-free residual against the noise model", fontsize=9)
    fig.tight_layout()
    return fig


def _errors(a: Analysis, plt: Any) -> Any | None:
    if a.scores.score is None or not a.scores.score.contacts:
        return None
    rows = [
        (
            float(np.linalg.norm(c.truth["p_sensor_m"])),
            float(c.truth["peak_force_n"]),
            float(c.errors.pos_err_m) * 1e3,
        )
        for c in a.scores.score.contacts
        if c.errors is not None and np.isfinite(c.errors.pos_err_m)
    ]
    if not rows:
        return None
    d, f, e = (np.array(x) for x in zip(*rows, strict=True))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
    axes[0].plot(d, e, "o", ms=4)
    axes[0].set_xlabel("distance from the sensor (m)")
    axes[0].set_ylabel("position error (mm)")
    axes[1].plot(f, e, "o", ms=4)
    axes[1].set_xlabel("peak force (N)")
    fig.suptitle("Error against distance and force (as the paper's Figs. 13-14)", fontsize=9)
    fig.tight_layout()
    return fig


def figures(a: Analysis, out_dir: Path | None = None, close: bool = False) -> list[Any]:
    """The report's figures; with ``out_dir``, each written there as PNG (atomically) under
    the names of :data:`NAMES`. Returns the matplotlib figures (none with ``close``: each
    is closed once written, as the CLI wants)."""
    plt = _plt()
    made = {
        "force.png": _force(a, plt),
        "events.png": _events(a, plt),
        "points.png": _points(a, plt),
        "residual.png": _residual(a, plt),
        "errors.png": _errors(a, plt),
    }
    out = []
    for name, fig in made.items():
        if fig is None:
            continue
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            with atomic_path(out_dir / name) as tmp:
                fig.savefig(tmp, dpi=110, format="png")
        if close:
            plt.close(fig)
        else:
            out.append(fig)
    return out


NAMES = ("force.png", "events.png", "points.png", "residual.png", "errors.png")
