"""The localization stage: each event's frames (the whole session's, or a window of a
long one read back from disk) to its peak wrench and contact point, checked against the
links' shapes."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.evidence import EvidenceSettings
from ftlog.contact.localize import (
    ContactFrames,
    Localization,
    LocalizeSettings,
    assign_link,
    localize_many,
    shape_misfit,
)
from ftlog.contact.surface import Surfaces
from ftlog.detect.events import Event, Thresholds, window_ns
from ftlog.detect.residual import offset_sigma
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.resources import package_paths
from ftlog.dynamics.rnea import link_poses
from ftlog.engine.result import EventResult
from ftlog.options import AnalyzeOptions
from ftlog.paper.method import localize_paper, spread_stride
from ftlog.parallel import even_parts, map_forked, threads

__all__ = [
    "EXACT_SHAPE_M",
    "FORK_EVENTS",
    "FORK_EVENTS_WHOLE",
    "LOCALIZE_CHUNK",
    "SHAPE_MISFIT",
    "EventWindow",
    "event_results",
    "exact_shape_hint",
    "localize_all",
    "localize_checked",
    "localize_in_parts",
    "surfaces_of",
]

F64 = NDArray[np.float64]


#: the shapes are taken as this many times farther from the contacts than their tolerance
#: says when the contacts' own points show it (:func:`ftlog.contact.localize.shape_misfit`)
SHAPE_MISFIT = 3.0


#: a shape tolerance (m) that takes the URDF's primitives as exact (the hint's suggestion)
EXACT_SHAPE_M = 0.001


def _localize_paper(
    model: RobotModel, q: F64, ext: F64, peak: int, opts: AnalyzeOptions
) -> Localization:
    """The paper's projection method and least-error search on one event's frames, in the
    sensor frame; the link is the one nearest the point (at the chosen pair's pose)."""
    fn = np.linalg.norm(ext[:, :3], axis=1)
    use = np.flatnonzero(fn >= opts.localize.min_fraction * fn[peak])
    stride = 1 if opts.paper_pairs == "adjacent" else spread_stride(ext[use, :3])
    res = localize_paper(ext[use, :3], ext[use, 3:], stride)
    nan3 = np.full(3, np.nan)
    if not np.isfinite(res.p_sensor).all():
        return Localization(
            None,
            nan3,
            nan3,
            float("nan"),
            float("nan"),
            float("nan"),
            int(use.size),
            False,
            "paper method: no pair could be solved",
        )
    k = int(use[res.pair])
    link, p_link, _ = assign_link(model, q[k], res.p_sensor)
    r, t = (
        link_poses(model, q[[peak]], [link])[link]
        if link in model.link_body()
        else (np.eye(3)[None], np.zeros((1, 3)))
    )
    p_peak = r[0] @ p_link + t[0]
    f, m = ext[use, :3], ext[use, 3:]
    dist = np.linalg.norm(np.cross(res.p_sensor, f) - m, axis=1) / fn[use]
    return Localization(
        link,
        p_link,
        p_peak,
        float(np.sqrt(np.mean(dist**2))),
        float("nan"),
        float("nan"),
        int(use.size),
        True,
        f"paper method: plane {res.plane}, |ζ| {res.zeta:.3g} N·m",
    )


@dataclass
class EventWindow:
    """The frames around events, for :func:`event_results`: rows ``base …`` of the session
    (the whole session, or a window of a long one read back from disk).

    Attributes
    ----------
    t_ns : (n,) ; q : (n, J) ; ext : (n, 6), sensor frame ; ok, free, valid : (n,)
    """

    base: int
    t_ns: NDArray[np.int64]
    q: F64
    ext: F64
    ok: NDArray[np.bool_]
    free: NDArray[np.bool_]
    valid: NDArray[np.bool_]


#: events localized together (:func:`ftlog.contact.localize.localize_many`): their frames
#: and poses are held at once, a few MB
LOCALIZE_CHUNK = 64


def event_results(
    items: Iterable[tuple[int, Event, EventWindow]],
    model: RobotModel,
    opts: AnalyzeOptions,
    settings: LocalizeSettings,
    sigma: tuple[float, float],
    surfaces: Surfaces,
    thr: Thresholds,
) -> list[EventResult]:
    """Events ``(i, session rows, the frames about them)`` with their peak wrenches and
    localizations, :data:`LOCALIZE_CHUNK` at a time (the items are taken as they come: a
    window of a long session read back from disk is let go once its event's frames are
    taken)."""
    out: list[EventResult] = []
    heads: list[EventResult] = []
    contacts: list[ContactFrames] = []

    def flush() -> None:
        locs = iter(
            localize_many(model, contacts, settings, sigma[0], sigma[1], surfaces)
            if contacts
            else []
        )
        for h in heads:
            out.append(h if h.loc is not _PENDING else replace(h, loc=next(locs)))
        heads.clear()
        contacts.clear()

    for i, e, w in items:
        s, end, peak = e.start - w.base, e.end - w.base, e.peak - w.base
        idx = np.flatnonzero(w.ok[s:end]) + s
        peak_local = min(int(np.searchsorted(idx, peak)), idx.size - 1)
        h = max(1, thr.smooth_samples // 2)
        pk = slice(max(s, peak - h), min(end, peak + h + 1))
        lo, hi = max(0, s - 1), min(len(w.t_ns), end + 1)
        loc = _PENDING
        if opts.method == "paper":
            loc = _localize_paper(model, w.q[idx], w.ext[idx], peak_local, opts)
        else:
            contacts.append(
                ContactFrames(
                    w.q[idx],
                    w.ext[idx, :3],
                    w.ext[idx, 3:],
                    peak_local,
                    offset_sigma(w.ext, w.free, w.t_ns, s, end),
                    w.t_ns[idx],
                )
            )
        heads.append(
            EventResult(
                i,
                e,
                *window_ns(w.t_ns, s, end),
                int(w.t_ns[peak]),
                np.mean(w.ext[pk, :3][w.ok[pk]], axis=0),
                np.mean(w.ext[pk, 3:][w.ok[pk]], axis=0),
                loc,
                bool((~w.valid[lo:hi]).any()),
            )
        )
        if len(heads) >= LOCALIZE_CHUNK:
            flush()
    flush()
    return out


#: the place of a localization still to come in :func:`event_results`
_PENDING = Localization(None, np.full(3, np.nan), np.full(3, np.nan), 0.0, 0.0, 0.0, 0, False)


#: events from which their localization goes to several processes (fewer take less time
#: than the processes' start): a long session's, analyzed in blocks (each event's frames read
#: back from disk, ~20 ms an event: an hour's 360 events took 7.7 s in one process, 5.6 s
#: in two)
FORK_EVENTS = 8


#: ... and a session's held whole in memory, whose events take ~9 ms each in one process:
#: forking its GiB while the outputs are written costs more than that (60 events: 2.4–2.7 s
#: end to end in one process, 3.1–3.4 s forked)
FORK_EVENTS_WHOLE = 200


def localize_in_parts(
    some: Callable[[list[int]], list[EventResult]],
    sizes: list[int],
    model: RobotModel,
    surfaces: Surfaces,
    fork_from: int = FORK_EVENTS,
) -> list[EventResult]:
    """``some(indices)`` over every event, their indices split into contiguous parts of about
    equal frames, each part in a process of its own (:func:`ftlog.parallel.map_forked`; the
    links' shapes read before, so that no process reads them again) from ``fork_from``
    events; results in order."""
    if len(sizes) < fork_from:
        return some(list(range(len(sizes))))
    for ln in model.urdf.links:
        surfaces.surface(ln)
    parts = even_parts(sizes, threads())
    return [r for part in map_forked(some, parts) for r in part]


def localize_checked(
    localize_events: Callable[[LocalizeSettings], list[EventResult]],
    model: RobotModel,
    opts: AnalyzeOptions,
    surfaces: Surfaces,
    warnings: list[str],
) -> tuple[list[EventResult], EvidenceSettings]:
    """``localize_events`` with the options' evidence settings (the primitives' tolerance
    ``--shape-tolerance``), and once more with the shapes' tolerance widened when this
    session's contacts show them farther off than it says (a warning); returns the results
    and the evidence settings used."""
    ev_settings = replace(opts.localize.evidence, primitive_sigma_m=opts.shape_tolerance_m)
    results = localize_events(replace(opts.localize, evidence=ev_settings))
    if opts.method == "paper":
        return results, ev_settings
    # do the shapes follow this session's contacts? where the lines alone pin a point,
    # its distance from the chosen link's shapes says how closely they do
    misfit = shape_misfit(model, [r.loc for r in results], surfaces)
    meshed = any(surfaces.meshed(ln) for ln in model.link_body())
    tol = ev_settings.surface_sigma_m if meshed else ev_settings.primitive_sigma_m
    if misfit is not None and misfit > SHAPE_MISFIT * tol:
        ev_settings = replace(
            ev_settings,
            surface_sigma_m=max(ev_settings.surface_sigma_m, misfit),
            primitive_sigma_m=max(ev_settings.primitive_sigma_m, misfit),
        )
        results = localize_events(replace(opts.localize, evidence=ev_settings))
        warnings.append(
            f"the contacts whose lines pin their point lie {misfit * 1e3:.1f} mm (median) "
            "from the links' shapes: localized taking the shapes as that far from the real "
            "surface (give the real geometry with --package-path, or --shape-tolerance)"
        )
    return results, ev_settings


def exact_shape_hint(
    results: list[EventResult], surfaces: Surfaces, ev: EvidenceSettings
) -> str | None:
    """A hint when contacts on links the URDF models by primitives are left uncertain along
    their lines of action: a tool modelled exactly (a probe's cylinder) pins them to its
    surface once ``--shape-tolerance`` says so. Where the lines meet well, the session's
    own check (:func:`localize_checked`) widens a tolerance the contacts contradict; it
    cannot narrow one from contacts whose lines do not pin their points, hence the hint."""
    if ev.primitive_sigma_m <= EXACT_SHAPE_M:
        return None
    links: dict[str, int] = {}
    for r in results:
        loc = r.loc
        if loc.localized or not loc.reason.startswith("uncertain") or not loc.hypotheses:
            continue
        best = max(loc.hypotheses, key=lambda h: h.share).link
        if surfaces.shapes(best) and not surfaces.meshed(best):
            links[best] = links.get(best, 0) + 1
    if not links:
        return None
    names = ", ".join(f"{n} ({k})" for n, k in sorted(links.items()))
    total = sum(links.values())
    what = "1 contact on a link" if total == 1 else f"{total} contacts on links"
    verb = "is" if total == 1 else "are"
    return (
        f"{what} the URDF gives boxes, cylinders or spheres ({names}) {verb} uncertain along "
        "their lines of action, the shapes taken to be within "
        f"{ev.primitive_sigma_m * 1e3:g} mm of the real surface; if they are exact (a "
        f"machined tool), --shape-tolerance {EXACT_SHAPE_M:g} lets the surface pin the points"
    )


def surfaces_of(model: RobotModel, opts: AnalyzeOptions) -> Surfaces:
    """The links' shapes the localization uses (meshes read on first use, through the
    package paths and the URDF's folder)."""
    return Surfaces(
        model.urdf,
        package_paths(opts.package_paths),
        opts.urdf.parent if opts.urdf is not None else None,
    )


def localize_all(
    events: list[Event],
    window_of: Callable[[Event], EventWindow],
    model: RobotModel,
    opts: AnalyzeOptions,
    sigma: tuple[float, float],
    surfaces: Surfaces,
    thr: Thresholds,
    warnings: list[str],
    fork_from: int = FORK_EVENTS,
) -> tuple[list[EventResult], EvidenceSettings]:
    """Every event localized (:func:`event_results`, in parts on several processes from
    ``fork_from`` events), checked against the links' shapes (:func:`localize_checked`):
    ``window_of(event)`` gives the frames about it (the whole session's, or a window read
    back from disk); ``sigma``: the external force's and moment's per-axis noise."""

    def localize_events(settings: LocalizeSettings) -> list[EventResult]:
        def some(idx: list[int]) -> list[EventResult]:
            # each event's frames taken when it comes (a window at a time in memory)
            return event_results(
                ((i, events[i], window_of(events[i])) for i in idx),
                model,
                opts,
                settings,
                sigma,
                surfaces,
                thr,
            )

        return localize_in_parts(
            some, [e.end - e.start for e in events], model, surfaces, fork_from
        )

    return localize_checked(localize_events, model, opts, surfaces, warnings)
