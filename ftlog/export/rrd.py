"""``session.rrd`` for the rerun viewer.

Everything is sent by columns (one ``send_columns`` call per entity and field), never one
call per sample. Entities:

- ``robot/<link>``: each link's pose in the sensor frame over time (decimated to
  ``pose_hz``), with its skeleton (segments to its child joints) and its collision
  primitives as static geometry.
- ``wrench/{measured,predicted,external}``: the six components as six named series of one
  entity (``fx_n`` … ``mz_nm``), SI units (decimated outside the events for long sessions,
  see :func:`write_rrd`).
- ``wrench/external/norm`` with ``wrench/threshold/{on,off}``: the detection signal.
- ``events``: one text log entry per event; ``contact/<id>``: at each event's peak the
  force arrow at the estimated point (0.002 m per N) and its lines of action.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftlog.contact.geometry import skeleton
from ftlog.dynamics.rnea import link_poses
from ftlog.errors import ExportError
from ftlog.export.atomic import atomic_path
from ftlog.pipeline import Analysis, EventResult

AXES = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")
ARROW_M_PER_N = 0.002
POSE_BLOCK = 32_768  # link poses computed and sent this many frames at a time
TIMELINE = "time"


def quat_xyzw(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4), x y z w (rerun's order), of rotation matrices (N, 3, 3).

    Shepperd's method: the largest of w², x², y², z² picks the formula, so no branch
    divides by a small number."""
    r = np.asarray(r, dtype=np.float64)
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    cand = np.stack((tr, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]), axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(r), 4))
    # w largest
    s = np.sqrt(np.maximum(1.0 + tr, 1e-300)) * 2.0
    q_w = np.stack(
        ((r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
         (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s), axis=1)  # fmt: skip
    # x, y, z largest
    sx = np.sqrt(np.maximum(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2], 1e-300)) * 2.0
    q_x = np.stack(
        (0.25 * sx, (r[:, 0, 1] + r[:, 1, 0]) / sx, (r[:, 0, 2] + r[:, 2, 0]) / sx,
         (r[:, 2, 1] - r[:, 1, 2]) / sx), axis=1)  # fmt: skip
    sy = np.sqrt(np.maximum(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2], 1e-300)) * 2.0
    q_y = np.stack(
        ((r[:, 0, 1] + r[:, 1, 0]) / sy, 0.25 * sy, (r[:, 1, 2] + r[:, 2, 1]) / sy,
         (r[:, 0, 2] - r[:, 2, 0]) / sy), axis=1)  # fmt: skip
    sz = np.sqrt(np.maximum(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1], 1e-300)) * 2.0
    q_z = np.stack(
        ((r[:, 0, 2] + r[:, 2, 0]) / sz, (r[:, 1, 2] + r[:, 2, 1]) / sz, 0.25 * sz,
         (r[:, 1, 0] - r[:, 0, 1]) / sz), axis=1)  # fmt: skip
    for i, qi in enumerate((q_w, q_x, q_y, q_z)):
        sel = k == i
        q[sel] = qi[sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def _series_rows(a: Analysis, max_points: int) -> np.ndarray:
    """Rows of the time series to log: all of them for a short session; for a long one every
    k-th row (at most ``max_points``), and every row within 0.5 s of an event."""
    n = len(a.frames.t_ns)
    if n <= max_points:
        return np.arange(n)
    step = int(np.ceil(n / max_points))
    mask = np.zeros(n, bool)
    mask[::step] = True
    t = a.frames.t_ns
    for ev in a.events:
        lo, hi = np.searchsorted(t, [ev.t_start_ns - 500_000_000, ev.t_end_ns + 500_000_000])
        mask[lo:hi] = True
    return np.flatnonzero(mask)


def write_rrd(a: Analysis, path: Path, pose_hz: float = 50.0, max_points: int = 200_000) -> None:
    """Write the rerun recording of ``a`` to ``path`` atomically.

    Time series of sessions longer than ``max_points`` samples are decimated outside the
    events (every sample within 0.5 s of an event is kept); the frame table keeps them all.
    """
    try:
        import rerun as rr
    except ImportError:  # pragma: no cover - rerun-sdk is a runtime dependency
        raise ExportError("rerun-sdk is not installed") from None
    fr = a.frames
    rec = rr.RecordingStream("ftlog", recording_id=Path(a.recording.path).stem)
    with atomic_path(path) as tmp:
        rec.save(tmp)
        t_s = fr.t_ns.astype(np.float64) * 1e-9
        keep = _series_rows(a, max_points)
        t_ns_keep = fr.t_ns[keep].astype("datetime64[ns]")
        for name, arr in (
            ("measured", fr.wrench),
            ("predicted", a.predicted),
            ("external", a.external),
        ):
            # one entity, six series: one time column and one call instead of six
            rows = arr[keep]
            ok = np.isfinite(rows).all(axis=1)
            rr.log(f"wrench/{name}", rr.SeriesLines(names=list(AXES)), static=True, recording=rec)
            rr.send_columns(
                f"wrench/{name}",
                indexes=[rr.TimeColumn(TIMELINE, timestamp=t_ns_keep[ok])],
                columns=rr.Scalars.columns(scalars=rows[ok]),
                recording=rec,
            )
        rr.send_columns(
            "wrench/external/norm",
            indexes=[rr.TimeColumn(TIMELINE, timestamp=t_ns_keep)],
            columns=rr.Scalars.columns(scalars=a.magnitude[keep]),
            recording=rec,
        )
        ends = rr.TimeColumn(TIMELINE, timestamp=t_s[[0, -1]])
        for lvl, val in (("on", a.thresholds.on_n), ("off", a.thresholds.off_n)):
            rr.send_columns(
                f"wrench/threshold/{lvl}",
                indexes=[ends],
                columns=rr.Scalars.columns(scalars=[val, val]),
                recording=rec,
            )

        # the robot
        urdf = a.model.urdf
        links = list(a.model.link_body())
        for ln in links:
            segs = [np.stack((p0, p1)) for p0, p1 in skeleton(urdf, ln)]
            rr.log(
                f"robot/{ln}/skeleton",
                rr.LineStrips3D(segs, radii=0.008),
                static=True,
                recording=rec,
            )
            for k, g in enumerate(urdf.links[ln].collisions):
                ent = f"robot/{ln}/collision_{k}"
                tr = g.link_T_geom.translation
                quat = quat_xyzw(g.link_T_geom.rotation[None])[0]  # x, y, z, w
                if g.kind == "box":
                    rr.log(
                        ent,
                        rr.Boxes3D(
                            centers=[tr], half_sizes=[np.asarray(g.size) / 2], quaternions=[quat]
                        ),
                        static=True,
                        recording=rec,
                    )
                elif g.kind == "sphere":
                    rr.log(
                        ent,
                        rr.Ellipsoids3D(centers=[tr], half_sizes=[[g.size[0]] * 3]),
                        static=True,
                        recording=rec,
                    )
                elif g.kind == "cylinder":
                    rr.log(
                        ent,
                        rr.Cylinders3D(
                            lengths=[g.size[1]], radii=[g.size[0]], centers=[tr], quaternions=[quat]
                        ),
                        static=True,
                        recording=rec,
                    )
        step = max(1, round(1.0 / (pose_hz * np.median(np.diff(t_s)))))
        sel = np.flatnonzero(fr.valid)[::step]
        for s0 in range(0, sel.size, POSE_BLOCK):  # a block of poses at a time: bounded memory
            blk = sel[s0 : s0 + POSE_BLOCK]
            poses = link_poses(a.model, fr.q[blk], links)
            pt = rr.TimeColumn(TIMELINE, timestamp=t_s[blk])
            for ln, (r, p) in poses.items():
                quat = quat_xyzw(r)  # x, y, z, w: rerun's order
                rr.send_columns(
                    f"robot/{ln}",
                    indexes=[pt],
                    columns=rr.Transform3D.columns(translation=p, quaternion=quat),
                    recording=rec,
                )
            del poses

        # events
        if a.events:
            tp = np.array([ev.t_peak_ns for ev in a.events], np.float64) * 1e-9
            texts = []
            for ev in a.events:
                where = (
                    f"on {ev.loc.link} at ({', '.join(f'{x:.3f}' for x in ev.loc.p_sensor)}) m"
                    if ev.loc.localized
                    else f"unlocalized: {ev.loc.reason}"
                )
                texts.append(
                    f"event {ev.event_id}: {ev.peak_force_n:.1f} N, "
                    f"{(ev.t_end_ns - ev.t_start_ns) * 1e-6:.0f} ms, {where}"
                )
            rr.send_columns(
                "events",
                indexes=[rr.TimeColumn(TIMELINE, timestamp=tp)],
                columns=rr.TextLog.columns(text=texts, level=["WARN"] * len(texts)),
                recording=rec,
            )
            for ev in a.events:
                rr.set_time(TIMELINE, timestamp=ev.t_peak_ns * 1e-9, recording=rec)
                if ev.loc.localized:
                    p = ev.loc.p_sensor
                    rr.log(
                        f"contact/{ev.event_id}/force",
                        rr.Arrows3D(
                            origins=[p - ev.force * ARROW_M_PER_N],
                            vectors=[ev.force * ARROW_M_PER_N],
                            labels=[f"{ev.peak_force_n:.0f} N"],
                        ),
                        recording=rec,
                    )
                lines = _lines_of_action(a, ev)
                if lines:
                    rr.log(
                        f"contact/{ev.event_id}/lines",
                        rr.LineStrips3D(lines, radii=0.001),
                        recording=rec,
                    )
        rec.flush()
        rec.disconnect()


def _lines_of_action(
    a: Analysis, ev: EventResult, n: int = 12, half_m: float = 0.3
) -> list[np.ndarray]:
    """A few lines of action of the event (Eq. 3), sensor frame, ``half_m`` either side of the
    point of each line nearest the sensor origin (or nearest the estimate)."""
    e = ev.event
    f = a.external[e.start : e.end, :3]
    m = a.external[e.start : e.end, 3:]
    fn = np.linalg.norm(f, axis=1)
    ok = np.isfinite(fn) & (fn > 0.3 * np.nanmax(fn))
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return []
    idx = idx[np.linspace(0, idx.size - 1, min(n, idx.size)).round().astype(int)]
    center = ev.loc.p_sensor if ev.loc.localized else np.zeros(3)
    fk, nk = f[idx], fn[idx, None]
    d = fk / nk
    p0 = np.cross(fk, m[idx]) / nk**2  # each line's point nearest the origin
    p0 = p0 + d * np.sum((center - p0) * d, axis=1, keepdims=True)
    seg = np.stack((p0 - half_m * d, p0 + half_m * d), axis=1)  # (lines, 2, 3)
    return list(seg)
