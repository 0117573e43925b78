"""The analysis of one session, end to end: read, model, align, compensate, detect, localize,
score. Each step is a call into its layer; this module only wires them together."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.evidence import EvidenceSettings
from ftlog.contact.localize import (
    ContactFrames,
    Localization,
    LocalizeSettings,
    assign_link,
    localize_many,
    nothing_beyond,
    shape_misfit,
)
from ftlog.contact.surface import Surfaces
from ftlog.detect.clock import (
    COARSE_STEP_S,
    ClockOffset,
    coarse_offset,
    estimate_offset,
    significant,
)
from ftlog.detect.compensate import BiasEstimate, at_rest
from ftlog.detect.convention import (
    WrenchScale,
    ambiguity_warning,
    describe,
    fit_convention,
    fit_mount,
    mount_warning,
    usable,
)
from ftlog.detect.events import Event, Thresholds, median_period_s, near_events, thin, window_ns
from ftlog.detect.passes import Compensation, PassSettings, Residual, compensate
from ftlog.detect.residual import ResidualStats, model_excess, offset_sigma
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.payload import PayloadEstimate, estimate_payload, tool_only, with_payload
from ftlog.dynamics.resources import package_paths
from ftlog.dynamics.rnea import accel_sensitivity, link_poses, sensor_wrench
from ftlog.dynamics.sensor_link import better_links
from ftlog.errors import AnalysisError, FtlogError
from ftlog.io.recording import Recording
from ftlog.io.session import Paths, read_session, session_paths
from ftlog.metrics.score import Score, load_truth, score
from ftlog.options import METHODS, WRENCH_KINDS, AnalyzeOptions
from ftlog.paper.method import PAIRS, localize_paper, spread_stride
from ftlog.parallel import even_parts, map_forked, threads
from ftlog.robot import scaled, session_model, wrench_chooser
from ftlog.rows import finite_rows, row_norms
from ftlog.timeline.frames import WRENCH_COLS, Frames, build_frames
from ftlog.timeline.store import MemoryStore

if TYPE_CHECKING:
    from ftlog.identification import Identification

F64 = NDArray[np.float64]
Progress = Callable[[str], None]


#: the default identifies the robot when the collision-free residual is this many times the
#: sensor's white noise, and keeps the identified model when it brings that excess (the
#: larger of force's and moment's) below ``IDENTIFY_GAIN`` of the nominal's
IDENTIFY_EXCESS = 3.0
IDENTIFY_GAIN = 0.8
#: a collision-free residual this many times the sensor's noise, with the model in use,
#: is a warning: the robot's own load is not explained, and weaker contacts are not seen
FAR_EXCESS = 10.0
#: the shapes are taken as this many times farther from the contacts than their tolerance
#: says when the contacts' own points show it (:func:`ftlog.contact.localize.shape_misfit`)
SHAPE_MISFIT = 3.0
#: a shape tolerance (m) that takes the URDF's primitives as exact (the hint's suggestion)
EXACT_SHAPE_M = 0.001
#: frames the default's identification uses (evenly spread; ``--identify``: 60 000)
AUTO_IDENTIFY_FRAMES = 20_000
#: the least noise floor (N, N·m) the excess is measured against: an ideal sensor's residual
#: is all model error, but too small to matter
FLOOR_MIN = (0.005, 0.0005)


@dataclass
class EventResult:
    """A detected event with its localization."""

    event_id: int
    event: Event
    t_start_ns: int
    t_end_ns: int
    t_peak_ns: int
    force: F64  # (3,) external force at the peak, sensor frame
    moment: F64  # (3,)
    loc: Localization
    touches_gap: bool

    @property
    def peak_force_n(self) -> float:
        return float(np.linalg.norm(self.force))


class RobotSeries(NamedTuple):
    """The robot over a session's frames: what the rerun recording logs of it (skeletons,
    primitives, poses; :meth:`ftlog.export.rrd.RrdStream.robot`), known once the frame
    table is built — before the contacts are detected, unless a clock offset found later
    builds the table again (the :class:`Series` then carries other frames)."""

    frames: Frames
    model: RobotModel
    recording_id: str

    def same_poses(self, other: RobotSeries) -> bool:
        """Whether ``other`` poses the same robot at the same frames (the same arrays)."""
        a, b = self.frames, other.frames
        return (
            a.t_ns is b.t_ns
            and a.q is b.q
            and a.valid is b.valid
            and self.model.urdf is other.model.urdf
            and list(self.model.link_body()) == list(other.model.link_body())
        )


class Series(NamedTuple):
    """What a session's time series are, final once its contacts are detected (before they
    are localized): what the rerun recording logs of them (:class:`ftlog.export.rrd.
    RrdStream`). Shapes as in :class:`Analysis`; ``windows_ns``: each event's
    ``[start, end)``."""

    frames: Frames
    predicted: F64
    external: F64
    magnitude: F64
    thresholds: Thresholds
    held_magnitude: F64 | None
    windows_ns: list[tuple[int, int]]
    model: RobotModel
    recording_id: str  # the recording's file name without its suffix

    def robot(self) -> RobotSeries:
        return RobotSeries(self.frames, self.model, self.recording_id)


@dataclass
class Analysis:
    """Everything an exporter needs about one analyzed session."""

    recording: Recording
    model: RobotModel
    urdf_source: str
    frames: Frames
    predicted: F64  # (N, 6)
    external: F64  # (N, 6)
    bias: BiasEstimate
    thresholds: Thresholds
    magnitude: F64  # (N,) smoothed |F_ext|
    in_contact: NDArray[np.bool_]  # (N,)
    events: list[EventResult]
    residual: ResidualStats
    warnings: list[str]
    truth: dict[str, Any] | None
    score: Score | None
    timings_s: dict[str, float]
    identification: Identification | None = None
    #: RMS |F| (N) and |M| (N·m) the acceleration estimates' predicted errors cause
    predicted_noise: tuple[float, float] | None = None
    tool: PayloadEstimate | None = None  # the tool's mass from the session
    clock: ClockOffset | None = None  # the joints' clock against the wrench's
    #: what the default analysis did about the model (identified it or not, and why)
    model_note: str | None = None
    #: the links' shapes the localization used (meshes read through the package paths)
    surfaces: Surfaces | None = None
    #: how far the joint stamps were moved back onto the wrench clock, ns
    joint_shift_ns: int = 0
    #: the evidence the localization used in the end (shape tolerances after the check)
    evidence: EvidenceSettings | None = None
    #: frames in the session and with a joint state (a long session's ``frames`` holds a
    #: subset: the rows the viewer shows, see :mod:`ftlog.engine`)
    n_frames: int = -1
    n_valid: int = -1
    #: the blocks' length, s, when analyzed in blocks (:mod:`ftlog.engine`)
    block_s: float | None = None
    #: and the head, s, the model, the clock offset and the filters were chosen on
    head_s: float | None = None
    #: where the head begins, s after the session's start (past a still start)
    head_from_s: float = 0.0
    #: advice on the localization (:func:`exact_shape_hint`), not a problem of the data
    localize_note: str | None = None
    #: (N,) |F_ext| averaged over the sustained scale (the held contacts' signal)
    held_magnitude: F64 | None = None
    #: the factors the recorded force and moment were taken with (:mod:`ftlog.detect.convention`)
    wrench_scale: WrenchScale = field(default_factory=WrenchScale)
    #: the collision-free residual over the sensor's own noise with the model used (NaN:
    #: not known; an external estimate has none)
    model_excess_x: float = float("nan")

    def head_text(self) -> str:
        """Where the session-level choices come from, for the report and the CLI."""
        if self.head_from_s <= 0:
            return f"the first {self.head_s or 0:g} s"
        return (
            f"{self.head_s or 0:g} s from {self.head_from_s:.1f} s on (the robot was still before)"
        )

    def point_at(self, ev: EventResult, t_ns: int) -> F64:
        """The event's contact point in the sensor frame at time ``t_ns`` (its link moves)."""
        if not ev.loc.localized or ev.loc.link is None:
            return np.full(3, np.nan)
        k = int(np.clip(np.searchsorted(self.frames.t_ns, t_ns), 0, len(self.frames.t_ns) - 1))
        q = self.frames.q[[k]]
        if not np.isfinite(q).all():
            return np.full(3, np.nan)
        r, t = link_poses(self.model, q, [ev.loc.link])[ev.loc.link]
        return r[0] @ ev.loc.p_link + t[0]  # type: ignore[no-any-return]


def predicted_accel_noise(model: RobotModel, frames: Frames) -> tuple[float, float] | None:
    """RMS |F| and |M| of the wrench error that each joint's predicted acceleration error
    (:class:`~ftlog.timeline.accel.JointFilter`) causes, over up to 200 evenly spread frames."""
    err = np.array(
        [
            frames.accel.joints[j].accel_error if j in frames.accel.joints else 0.0
            for j in model.joint_names
        ]
    )
    idx = thin(np.flatnonzero(frames.valid), 200)
    if not len(idx) or not np.isfinite(err).all():
        return None
    sens = accel_sensitivity(model, frames.q[idx], frames.dq[idx], frames.ddq[idx])
    var = np.einsum("njc,j->nc", sens**2, err**2)  # independent errors per joint
    return float(np.sqrt(var[:, :3].sum(1).mean())), float(np.sqrt(var[:, 3:].sum(1).mean()))


def _unit_checks(
    model: RobotModel, frames: Frames, pred: F64, free: NDArray[np.bool_] | None = None
) -> list[str]:
    """Warnings for data whose units look wrong: a wrench in mN (or kN) instead of N, from
    the measured force against the robot's predicted load (and, when that is off, the links
    whose orientation explains the readings better: :mod:`ftlog.dynamics.sensor_link`, on
    the ``free`` frames); joint angles in degrees, from their range."""
    out = []
    ok = frames.valid & finite_rows(pred)
    idx = thin(np.flatnonzero(ok))  # medians (and ranges) need no more rows
    if ok.sum() > 100:
        fm = row_norms(frames.wrench[idx, :3])
        fp = row_norms(pred[idx, :3])
        ratio = float(np.median(fm)) / max(float(np.median(fp)), 1e-9)
        if float(np.median(fp)) > 1.0 and not 0.2 < ratio < 5.0:
            unit = (
                " (as if in mN)"
                if 200 < ratio < 5000
                else (" (as if in kN)" if 2e-4 < ratio < 5e-3 else "")
            )
            rows = idx if free is None else thin(np.flatnonzero(ok & free))
            fits = better_links(
                model.urdf,
                model.sensor,
                model.joint_names,
                frames.q[rows],
                frames.wrench[rows, :3],
                pred[rows, :3],
            )
            elsewhere = (
                f"; or the sensor is not at `{model.sensor}`: its readings are the weight of "
                f"{fits[0].mass_kg:.3g} kg turning with "
                + " or ".join(f"`{f.link}` (the URDF: {f.carried_kg:.3g} kg)" for f in fits[:3])
                + f", within {fits[0].residual_n:.2g} N (--sensor-frame {fits[0].link})"
                if fits
                else ""
            )
            out.append(
                f"the measured force is {ratio:.3g}× the robot's predicted load{unit}: "
                "check the wrench's units and the URDF's masses" + elsewhere
            )
    reach = np.abs(frames.q[idx]).max(axis=0) if len(idx) else None
    for i, jn in enumerate(model.joint_names):
        j = model.urdf.joints[jn]
        if j.type == "prismatic" or reach is None:
            continue
        if float(reach[i]) > 2 * np.pi + 0.5:
            out.append(
                f"joint {jn} reaches {float(reach[i]):.4g} rad, more than a "
                "turn: are the joint states in degrees?"
            )
    return out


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


def score_events(analysis: Analysis) -> None:
    """Score the analysis' events against its ground truth, when it has some (sets
    ``analysis.score``)."""
    if analysis.truth is None:
        return
    rows = [
        {
            "event_id": r.event_id,
            "t_start_ns": r.t_start_ns,
            "t_end_ns": r.t_end_ns,
            "link": r.loc.link,
            "force": r.force,
            "p_at": (lambda t, r=r: analysis.point_at(r, t)),
        }
        for r in analysis.events
    ]
    analysis.score = score(analysis.truth, rows)


def frame_columns(
    frames: Frames, predicted: F64, external: F64, in_contact: NDArray[np.bool_]
) -> dict[str, NDArray[np.generic]]:
    """The frame table's columns (``schemas/frame_table.json``) as views of the arrays."""
    extra: dict[str, NDArray[np.generic]] = {}
    for i, c in enumerate(WRENCH_COLS):
        extra["pred_" + c] = predicted[:, i]
    for i, c in enumerate(WRENCH_COLS):
        extra["ext_" + c] = external[:, i]
    extra["in_contact"] = in_contact
    return frames.columns(extra)


def pass_settings(opts: AnalyzeOptions) -> PassSettings:
    """What the compensation's passes take of the options."""
    return PassSettings(opts.bias_window_s, opts.bias_mode, opts.detection, opts.free_margin_s)


def identified_of(ident: Identification | None) -> Callable[[Any], BiasEstimate] | None:
    """The identified bias and drift as a tare for stamps, when the robot was identified."""
    if ident is None:
        return None
    from ftlog.identification import identified_bias

    return lambda t: identified_bias(ident, t)


def in_memory(frames: Frames, pred: F64) -> Residual:
    """A session's frames and their prediction (N, 6) held whole, for the passes."""
    t = frames.t_ns
    store = MemoryStore(
        t,
        {
            "wrench": frames.wrench,
            "pred": pred,
            "rest": at_rest(frames.dq, frames.ddq, frames.valid),
        },
    )
    ok = frames.valid & finite_rows(frames.wrench - pred)
    return Residual(store, frames.valid, ok, int(t[0]) if len(t) else 0, median_period_s(t))


def _compensate(
    frames: Frames, pred: F64, opts: AnalyzeOptions, ident: Identification | None
) -> Compensation:
    """:func:`~ftlog.detect.passes.compensate` of a session held whole."""
    return compensate(in_memory(frames, pred), pass_settings(opts), identified_of(ident))


def analyze(
    path: Paths,
    opts: AnalyzeOptions | None = None,
    progress: Progress | None = None,
    table_ready: Callable[[dict[str, NDArray[np.generic]]], None] | None = None,
    series_ready: Callable[[Series], None] | None = None,
    robot_ready: Callable[[RobotSeries], None] | None = None,
) -> Analysis:
    """Analyze one recording.

    Parameters
    ----------
    path : the session: a recording (MCAP, ROS 1 bag, ROS 2 bag folder), several files of
        one session (or a folder of them), merged by time
    opts : AnalyzeOptions
    progress : callable, optional
        Called with a short line at each stage (the CLI prints it on stderr).
    table_ready : callable, optional
        Called with the frame table's columns (:func:`frame_columns`) as soon as they are
        final (after detection, before localization), so that a caller can write them while
        the analysis goes on.
    series_ready : callable, optional
        Called with the :class:`Series` at the same moment, for the same reason.
    robot_ready : callable, optional
        Called with the :class:`RobotSeries` once the frame table is built and the dynamics
        predicted (the table may be built again later: see there).
    """
    opts = opts or AnalyzeOptions()
    check_options(opts)
    say = progress or (lambda _msg: None)
    say(f"reading {path}")
    t0 = time.perf_counter()
    return analyze_recording(  # (the recording is held by the analysis alone: see there)
        read_session(path, opts.wrench_topic, opts.joints_topic, say, wrench_chooser(opts)),
        session_paths(path)[0].stem,
        opts,
        progress,
        table_ready,
        time.perf_counter() - t0,
        series_ready,
        robot_ready,
    )


def floored_excess(ext: F64, free: NDArray[np.bool_]) -> tuple[float, float, float, float, float]:
    """:func:`~ftlog.detect.residual.model_excess` of ``ext`` (N, 6) over the ``free`` (N,)
    frames with its floors held at ``FLOOR_MIN`` at least: (excess, the larger of force's and
    moment's RMS over their floor; force RMS; force floor; moment RMS; moment floor)."""
    f_rms, f_floor, m_rms, m_floor = model_excess(ext, free)
    f_floor, m_floor = max(f_floor, FLOOR_MIN[0]), max(m_floor, FLOOR_MIN[1])
    return max(f_rms / f_floor, m_rms / m_floor), f_rms, f_floor, m_rms, m_floor


def far_residual(excess: float, f_rms: float, m_rms: float, thr: Thresholds) -> str:
    """The warning for a model that leaves ``excess`` × the sensor's noise unexplained."""
    return (
        f"the model in use leaves a collision-free residual of {f_rms:.3g} N / {m_rms:.3g} N·m "
        f"per axis ({excess:.0f}× the sensor's noise): the robot's own load is not explained, "
        f"and the detection's on-level is {thr.on_n:.3g} N, so weaker contacts could not be "
        "seen (check the URDF against the robot, its tool (--payload) and the sensor frame)"
    )


def check_options(opts: AnalyzeOptions) -> None:
    """Refuse an unknown method or pair choice (one line each)."""
    if opts.method not in METHODS:
        raise AnalysisError(f"unknown method {opts.method!r}; choose from {', '.join(METHODS)}")
    if opts.wrench_kind not in WRENCH_KINDS:
        raise AnalysisError(
            f"unknown wrench kind {opts.wrench_kind!r}; choose from {', '.join(WRENCH_KINDS)}"
        )
    if opts.wrench_kind == "external" and opts.identify:
        raise AnalysisError(
            "--identify needs a measured wrench: an external estimate carries nothing of the "
            "robot's own load to identify"
        )
    if opts.paper_pairs not in PAIRS:
        raise AnalysisError(
            f"unknown paper pairs {opts.paper_pairs!r}; choose from {', '.join(PAIRS)}"
        )


def analyze_recording(
    rec: Recording,
    name: str,
    opts: AnalyzeOptions | None = None,
    progress: Progress | None = None,
    table_ready: Callable[[dict[str, NDArray[np.generic]]], None] | None = None,
    read_s: float = 0.0,
    series_ready: Callable[[Series], None] | None = None,
    robot_ready: Callable[[RobotSeries], None] | None = None,
) -> Analysis:
    """:func:`analyze` on a recording already read (``name``: the session's, for reports)."""
    opts = opts or AnalyzeOptions()
    check_options(opts)
    say = progress or (lambda _msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter() - read_s
    model, urdf_source, rec = session_model(rec, opts)
    beyond = nothing_beyond(model)
    if beyond is not None and beyond not in rec.notes:
        rec.notes.append(beyond)
    warnings = list(rec.warnings)
    extra = sorted(rec.joints.name_set() - set(model.joint_names))
    if extra:
        warnings.append(
            f"{rec.joints.topic}: joints not in the URDF are ignored: {', '.join(extra[:6])}"
        )
    shift_ns = 0  # how far the joints' stamps are moved back onto the wrench clock
    if opts.time_offset_s is not None:  # the user's: the joints' clock runs this far ahead
        shift_ns = round(opts.time_offset_s * 1e9)
    frame_warnings: list[str] = []  # the frame table's: replaced when the clock is corrected

    def shifted() -> Recording:
        """The recording with the joints' stamps moved back by ``shift_ns`` (new stamps)."""
        if not shift_ns:
            return rec
        return replace(rec, joints=replace(rec.joints, t_ns=rec.joints.t_ns - shift_ns))

    def frame_table() -> Frames:
        frame_warnings.clear()
        return build_frames(
            rec.wrench,
            shifted().joints,
            model.joint_names,
            opts.gap_periods,
            opts.accel_window_s,
            frame_warnings,
            fixed=opts.fixed_joints,
        )

    frames = frame_table()
    timings["read"] = time.perf_counter() - t0
    ident = None

    def identify_here(base: RobotModel, max_frames: int | None = None) -> Identification:
        from ftlog.identification import IdentifySettings, identification_frames, identify_frames

        t_id = time.perf_counter()
        say("identifying the robot on the session itself")
        settings = IdentifySettings(detection=opts.detection, free_margin_s=opts.free_margin_s)
        if max_frames is not None:
            settings = replace(settings, max_frames=max_frames)
        id_frames = identification_frames(
            shifted(), base, opts.gap_periods, settings, opts.fixed_joints, max_frames
        )
        out = identify_frames(base, [id_frames], [name], settings, say)
        timings["identify"] = time.perf_counter() - t_id
        return out

    say(f"dynamics on {len(frames.t_ns)} frames")
    t1 = time.perf_counter()
    n = len(frames.t_ns)
    pred = sensor_wrench(model, frames.q, frames.dq, frames.ddq)  # NaN where not valid
    timings["dynamics"] = time.perf_counter() - t1
    if robot_ready is not None:  # (from here the analysis runs on one thread for a while)
        robot_ready(RobotSeries(frames, model, Path(rec.path).stem))
    scale = WrenchScale() if opts.wrench_scale is None else WrenchScale(*opts.wrench_scale)
    if scale.applied:
        scale = replace(scale, source="given")
    elif opts.wrench_scale is None and not model.external:  # reversed, N·mm: from the load
        fit_rows = usable(frames.wrench, pred, frames.valid)
        scale = fit_convention(frames.wrench, pred, fit_rows)
        unsure = ambiguity_warning(scale)
        if unsure is not None:
            warnings.append(unsure)
        # a sensor turned against its URDF frame (on every frame, the URDF's model: a fit of
        # medians, which contacts do not move)
        mount = mount_warning(fit_mount(frames.t_ns, frames.wrench, pred, fit_rows), model.sensor)
        if mount is not None:
            warnings.append(mount)
        if scale.applied:
            rec = replace(rec, wrench=scaled(rec.wrench, (scale.force, scale.moment)))
            frames = replace(frames, wrench=rec.wrench.wrench)
            warnings.append(describe(scale))
    if opts.identify:  # (on the readings as the convention has them)
        ident = identify_here(model)
        model = ident.model
        warnings.extend(ident.warnings)
        rec.notes.extend(n for n in ident.notes if n not in rec.notes)
        pred = sensor_wrench(model, frames.q, frames.dq, frames.ddq)

    def shift_joints(delta_s: float) -> tuple[Frames, F64]:
        """The joints' stamps moved back by ``delta_s`` (their clock ran that far ahead):
        the frame table and the prediction (of the model as it is then) again."""
        nonlocal shift_ns
        shift_ns += round(delta_s * 1e9)
        fr = frame_table()
        return fr, sensor_wrench(model, fr.q, fr.dq, fr.ddq)

    t2 = time.perf_counter()
    coarse = 0.0
    if opts.time_offset_s is None and not model.external:  # clocks apart by up to seconds
        found = coarse_offset(frames.t_ns, frames.wrench, pred, frames.valid)
        if found is not None:
            coarse = found
            say(f"the joints' clock runs about {coarse * 1e3:.0f} ms ahead: correcting")
            frames, pred = shift_joints(coarse)
    comp = _compensate(frames, pred, opts, ident)
    tool = None
    if (
        opts.payload is None
        and opts.tool_estimate
        and ident is None
        and not model.external
        and tool_only(model)
    ):
        # the tool's weight from the poses the session visits (a URDF without the tool's mass)
        nominal, raw = model, frames.wrench - pred
        for _ in range(3):  # the contacts found change once the tool is known: refit
            sig = comp.sigma
            est_tool = estimate_payload(
                nominal, frames.t_ns, frames.q, frames.dq, frames.ddq, raw, comp.free, sig
            )
            if est_tool is None or not est_tool.applied:
                tool = tool or est_tool
                break
            done = tool is not None and abs(est_tool.mass_kg - tool.mass_kg) < 0.2 * (
                est_tool.mass_sigma_kg
            )
            tool = est_tool
            model = with_payload(nominal, tool)
            pred = sensor_wrench(model, frames.q, frames.dq, frames.ddq)
            comp = _compensate(frames, pred, opts, ident)
            if done:
                break
    shown: Compensation | None = None  # what the hooks were given

    def show(fr: Frames, pr: F64, c: Compensation) -> None:
        """The frame table and the series to the hooks: from here on they are written
        while the checks below run and the contacts are localized (given again when a
        check changes them: a clock offset, a model identified on the session)."""
        nonlocal shown
        shown = c
        if table_ready is not None:
            table_ready(frame_columns(fr, pr, c.ext, near_events(c.events, n, 0)))
        if series_ready is not None:
            windows = [window_ns(fr.t_ns, e.start, e.end) for e in c.events]
            stem = Path(rec.path).stem
            series_ready(Series(fr, pr, c.ext, c.mag, c.thresholds, c.held, windows, model, stem))

    show(frames, pred, comp)
    clock = ClockOffset(0.0, 0.0, False, "none")
    if opts.time_offset_s is not None:
        clock = ClockOffset(opts.time_offset_s, 0.0, True, "given")
    elif not model.external:  # (an external estimate has no prediction to time it by)
        total = coarse
        if coarse:
            clock = ClockOffset(coarse, COARSE_STEP_S, True, "estimated")
        for _ in range(3):  # first-order estimates: a few rounds converge on a large offset
            est = estimate_offset(frames.t_ns, pred, comp.ext, comp.free, comp.sigma)
            if est is None:
                break
            delta, sd = est
            if not significant(delta, sd):
                clock = ClockOffset(total + delta, sd, total != 0.0, "estimated")
                break
            total += delta
            clock = ClockOffset(total, sd, True, "estimated")
            say(f"correcting a clock offset of {total * 1e3:.2f} ms")
            frames, pred = shift_joints(delta)
            comp = _compensate(frames, pred, opts, ident)
            if abs(delta) < 0.05 * abs(total):
                break
    model_note = None
    seen: tuple[Compensation, float, float, float] | None = None  # (comp, excess, f, m RMS)
    if opts.identify is None and ident is None and not model.external:
        # the default: identify when the nominal model leaves more than the sensor's noise
        excess, f_rms, f_floor, m_rms, m_floor = floored_excess(comp.ext, comp.free)
        seen = (comp, excess, f_rms, m_rms)
        trial = None
        if excess > IDENTIFY_EXCESS:
            try:
                trial = identify_here(model, AUTO_IDENTIFY_FRAMES)
            except (FtlogError, np.linalg.LinAlgError) as exc:  # optional: keep the URDF's
                model_note = f"identification on the session failed ({exc}); the URDF's kept"
        if trial is not None:
            t_pred = sensor_wrench(trial.model, frames.q, frames.dq, frames.ddq)
            t_comp = _compensate(frames, t_pred, opts, trial)
            f2, _, m2, _ = model_excess(t_comp.ext, t_comp.free)
            before = f"{f_rms:.3g} N / {m_rms:.3g} N·m"
            after = max(f2 / f_floor, m2 / m_floor)
            if after < IDENTIFY_GAIN * excess:
                ident, model, pred, comp = trial, trial.model, t_pred, t_comp
                warnings.extend(ident.warnings)
                rec.notes.extend(n for n in ident.notes if n not in rec.notes)
                model_note = (
                    f"the URDF's model left a collision-free residual of {before} "
                    f"({excess:.1f}× the sensor's noise): identified the robot on the session, "
                    f"residual now {f2:.3g} N / {m2:.3g} N·m ({after:.1f}×; --no-identify to "
                    "keep the URDF's)"
                )
            else:
                model_note = (
                    f"the URDF's model leaves a collision-free residual of {before} "
                    f"({excess:.1f}× the sensor's noise); identification on the session did not "
                    f"lower it ({f2:.3g} N / {m2:.3g} N·m: the motion does not excite the "
                    "parameters, or the error is not the model's), so the URDF's is kept and "
                    "the points are less sure by about that residual over the contact force"
                )
    excess_now = float("nan")
    if not model.external:  # with the model kept (measured above when it is the nominal)
        if seen is not None and seen[0] is comp:
            _, excess_now, f_rms, m_rms = seen
        else:
            excess_now, f_rms, _, m_rms, _ = floored_excess(comp.ext, comp.free)
        if excess_now > FAR_EXCESS:
            warnings.append(far_residual(excess_now, f_rms, m_rms, comp.thresholds))
    warnings.extend(frame_warnings)
    # the joint samples now live on the wrench clock; their per-message arrays are not needed
    rec = shifted()
    rec.joints = replace(rec.joints, position=rec.joints.position[:0])
    rec.joints.velocity = rec.joints.velocity[:0]
    ext, bias, events, thr, mag, ok = (
        comp.ext,
        comp.bias,
        comp.events,
        comp.thresholds,
        comp.mag,
        comp.ok,
    )
    if not model.external and sum(b.mass for b in model.bodies) <= 0:  # (a tool's has)
        massless = all(
            lk.inertial is None or lk.inertial.mass <= 0 for lk in model.urdf.links.values()
        )
        warnings.append(
            "no link of the URDF has a mass (<inertial>): the description carries no "
            "dynamics (a xacro may need an argument for them, franka_description's "
            "gazebo:=true), so nothing of the robot's own load is predicted"
            if massless
            else f"the URDF gives no mass to anything the sensor {model.sensor} carries; "
            "give the tool's with --payload MASS,CX,CY,CZ"
        )
    warnings.extend(bias.notes)
    if not model.external:  # (the readings' units against the predicted load)
        warnings.extend(_unit_checks(model, frames, pred, comp.free))
    timings["detect"] = time.perf_counter() - t2

    if comp is not shown:
        show(frames, pred, comp)
    in_contact = near_events(events, n, 0)
    free = comp.free  # collision-free: valid, and farther than a margin from every event
    stats, (sigma_f, sigma_m) = comp.noise

    say(f"localizing {len(events)} events")
    t3 = time.perf_counter()
    # the links' shapes for contacts whose force never turns (meshes read on first use)
    surfaces = Surfaces(
        model.urdf,
        package_paths(opts.package_paths),
        opts.urdf.parent if opts.urdf is not None else None,
    )
    whole = EventWindow(0, frames.t_ns, frames.q, ext, ok, free, frames.valid)

    def localize_events(settings: LocalizeSettings) -> list[EventResult]:
        def some(idx: list[int]) -> list[EventResult]:
            return event_results(
                ((i, events[i], whole) for i in idx),
                model,
                opts,
                settings,
                (sigma_f, sigma_m),
                surfaces,
                thr,
            )

        sizes = [e.end - e.start for e in events]
        return localize_in_parts(some, sizes, model, surfaces, FORK_EVENTS_WHOLE)

    results, ev_settings = localize_checked(localize_events, model, opts, surfaces, warnings)
    timings["localize"] = time.perf_counter() - t3

    truth = load_truth(rec.metadata)
    analysis = Analysis(
        rec,
        model,
        urdf_source,
        frames,
        pred,
        ext,
        bias,
        thr,
        mag,
        in_contact,
        results,
        stats,
        warnings,
        truth,
        None,
        timings,
        ident,
        predicted_accel_noise(model, frames),
        tool,
        clock,
        model_note,
        surfaces,
        shift_ns,
        ev_settings,
        n,
        int(frames.valid.sum()),
        localize_note=exact_shape_hint(results, surfaces, ev_settings),
        held_magnitude=comp.held,
        wrench_scale=scale,
        model_excess_x=excess_now,
    )
    score_events(analysis)
    timings["total"] = time.perf_counter() - t0
    return analysis
