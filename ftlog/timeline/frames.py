"""The frame table: one row per wrench sample, joint states aligned to the wrench clock.

Joint positions (and velocities, where the messages carry them) are interpolated linearly
onto the wrench stamps, never across a gap of more than ``gap_periods`` joint periods and
never beyond the first or last joint sample: such rows keep their measured wrench, get NaN
joint states and ``valid = False``.

Accelerations are never recorded. They are estimated by a centred Savitzky–Golay filter
(second derivative, polynomial order 3) on the joint positions resampled to a uniform grid at
the median joint period, one segment between gaps at a time: positions are the most precise
signal an encoder gives (2^-20 rev quantization ≈ 1.7e-6 rad RMS, against ~2e-3 rad/s noise on
a reported velocity). The filter is symmetric, so its delay is zero (the analysis is offline);
its noise gain is reported as ``AccelFilter.noise_gain`` (rad/s² per rad of position noise).
Velocities missing from the messages come from the same filter's first derivative.

:func:`build_frames` runs, on each of the joints' time lines in turn, the steps of
:mod:`ftlog.timeline.joint_lines` (second publishers and a driver's repeats dropped, the
stamps on the controller's clock, the period, the gaps), then :func:`estimate_line` (each
gap-free segment onto its uniform grid, filtered, and onto the wrench clock:
:mod:`ftlog.timeline.resample`), and assembles the :class:`Frames` of them all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import polars as pl
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.recording import JointStream, WrenchStream
from ftlog.parallel import run_blocks
from ftlog.timeline.accel import (
    JointFilter,
    choose_filter,
    fixed_filter,
    ici_derivatives,
    ladder,
    min_window,
    quantum,
)
from ftlog.timeline.accel_steps import (
    Junctions,
    find_junctions,
    fit_across,
    fit_kinks,
    fit_pieces,
    side_of_step,
)
from ftlog.timeline.accel_steps import distance as step_distance
from ftlog.timeline.accel_steps import half_width as steps_half
from ftlog.timeline.joint_lines import (
    FramePlan,
    TimeLine,
    check_velocities,
    describe,
    drop_repeats,
    drop_second_publisher,
    find_gaps,
    measure_period,
    split_time_lines,
    to_controller_clock,
)
from ftlog.timeline.resample import JointStates, Segment, interp_weights, segment_on_grid
from ftlog.timeline.savgol import edge_rows, savgol_coeffs, savgol_filter

__all__ = [
    "WRENCH_COLS",
    "AccelFilter",
    "FramePlan",
    "FrameSettings",
    "Frames",
    "LineEstimate",
    "build_frames",
    "estimate_line",
    "noise_gain",
]

WRENCH_COLS = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")


@dataclass(frozen=True)
class AccelFilter:
    """The acceleration estimator: a Savitzky–Golay filter per joint (:mod:`ftlog.timeline.accel`).

    Attributes
    ----------
    mode : str
        ``auto`` (each joint's order and window chosen from its own noise and motion) or
        ``fixed`` (``--accel-window``).
    joints : dict of str to JointFilter
        Per model joint (fixed joints, ``--fixed-joint``, have none).
    still_s : float
        Seconds of frames where every joint was still (acceleration and filtered velocity
        insignificant), where the inertial terms are set to zero instead of filter noise.
    """

    mode: str
    joints: dict[str, JointFilter]
    still_s: float = 0.0
    delay_s: float = 0.0  # centred filters: zero-phase (the analysis is offline)
    #: per joint, the instants (ns, its grid's) of the acceleration steps found in its
    #: positions and fitted across (:mod:`ftlog.timeline.accel_steps`)
    steps_ns: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    #: the instants (ns) where every joint of a time line kinks smoothly (the jerk steps:
    #: a quintic ramp's start or end), fitted across
    kinks_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def n_steps(self) -> int:
        """Acceleration steps found, all joints together."""
        return sum(len(v) for v in self.steps_ns.values())

    @property
    def window(self) -> int:
        """The longest window, samples (a summary for one-line reports)."""
        return max((f.window for f in self.joints.values()), default=0)


@dataclass
class Frames:
    """Numpy view of the frame table (see ``schemas/frame_table.json``).

    Attributes
    ----------
    t_ns : ndarray, shape (N,), int64
    wrench : ndarray, shape (N, 6)
        Measured, sensor frame.
    q, dq, ddq : ndarray, shape (N, J)
        Joint states on the wrench clock, NaN where ``valid`` is False.
    valid : ndarray, shape (N,), bool
        The joint state is known (interpolated inside a sampled interval).
    """

    joint_names: list[str]
    t_ns: NDArray[np.int64]
    wrench: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    ddq: NDArray[np.float64]
    valid: NDArray[np.bool_]
    accel: AccelFilter
    velocity_source: str
    joint_period_s: float
    n_gaps: int
    sources: list[str] = field(default_factory=list)  # one line per joint time line
    #: each time line's (its joints' names) median period, ns (of the updates it carries)
    periods_ns: dict[tuple[str, ...], float] = field(default_factory=dict)
    #: each time line's messages dropped as the driver's repeats (:mod:`ftlog.timeline.joint_clock`)
    republished: dict[tuple[str, ...], int] = field(default_factory=dict)
    #: the time lines put on the controller's clock, with their stamps' median and 99th
    #: percentile delay, s
    retimed: dict[tuple[str, ...], tuple[float, float]] = field(default_factory=dict)
    #: the time lines whose messages' velocities do not follow their positions, with their
    #: misfit (:func:`ftlog.timeline.joint_velocity.velocity_misfit`): differentiated instead
    unfollowed: dict[tuple[str, ...], float] = field(default_factory=dict)

    def to_polars(self, extra: dict[str, NDArray[np.generic]] | None = None) -> pl.DataFrame:
        """The frame table as a polars DataFrame (SI units in every column)."""
        return pl.DataFrame(self.columns(extra))

    def columns(
        self, extra: dict[str, NDArray[np.generic]] | None = None
    ) -> dict[str, NDArray[np.generic]]:
        """The frame table's columns by name, as views of the arrays (no copy)."""
        cols: dict[str, NDArray[np.generic]] = {"t_ns": self.t_ns}
        for i, c in enumerate(WRENCH_COLS):
            cols[c] = self.wrench[:, i]
        for prefix, arr in (("q_", self.q), ("dq_", self.dq), ("ddq_", self.ddq)):
            for i, j in enumerate(self.joint_names):
                cols[prefix + j] = arr[:, i]
        cols["valid"] = self.valid
        if extra:
            cols.update(extra)
        return cols


@dataclass(frozen=True)
class FrameSettings:
    """How the frame table is built (the options of ``ftlog analyze`` it takes).

    Attributes
    ----------
    gap_periods : float
        A joint-sample interval longer than this many median periods (of that joint's own
        time line) is a gap.
    accel_window_s : float, optional
        A fixed Savitzky–Golay window, seconds (``--accel-window``); by default each joint's
        order and window are chosen from its own noise and motion (:mod:`ftlog.timeline.accel`).
    accel_order : int, optional
        The fixed filter's polynomial order (default 3).
    """

    gap_periods: float = 5.0
    accel_window_s: float | None = None
    accel_order: int | None = None

    @property
    def mode(self) -> str:
        """The :class:`AccelFilter`'s mode: ``auto`` or ``fixed``."""
        return "auto" if self.accel_window_s is None else "fixed"


def build_frames(
    wrench: WrenchStream,
    joints: JointStream,
    joint_names: list[str],
    gap_periods: float = 5.0,
    accel_window_s: float | None = None,
    warnings: list[str] | None = None,
    accel_order: int | None = None,
    fixed: dict[str, float] | None = None,
    plan: FramePlan | None = None,
    *,
    settings: FrameSettings | None = None,
    joint_shift_ns: int = 0,
) -> Frames:
    """Align the joint stream to the wrench clock and estimate accelerations.

    Parameters
    ----------
    wrench, joints : the decoded streams
    joint_names : list of str
        The model's joints, in column order.
    gap_periods, accel_window_s, accel_order
        The :class:`FrameSettings`' (given one by one, or as ``settings``).
    warnings : list of str, optional
        Appended to with one line per data problem.
    fixed : dict of str to float, optional
        Joints the recording does not carry, held at a value (``--fixed-joint``).
    plan : FramePlan, optional
        The session's filters, periods and segment starts, for one block of a long
        session (its anchors are moved on for the next block).
    settings : FrameSettings, optional
        In place of ``gap_periods``, ``accel_window_s`` and ``accel_order``.
    joint_shift_ns : int
        How far the joints' clock runs ahead of the wrench's, ns: the joints' stamps are
        taken as ``joints.t_ns - joint_shift_ns`` (``joints`` is left as it is).
    """
    warn = warnings if warnings is not None else []
    cfg = _settings(settings, gap_periods, accel_window_s, accel_order)
    fixed = fixed or {}
    tw = wrench.t_ns
    span = int(tw[0]), int(tw[-1])  # the wrench clock's first and last stamps
    t_joints = joints.t_ns - joint_shift_ns if joint_shift_ns else joints.t_ns
    states = JointStates.held(len(tw), joint_names, fixed)
    moving = [j for j in joint_names if j not in fixed]
    cols = [joint_names.index(j) for j in moving]
    lines = split_time_lines(t_joints, joints, moving, cols) if moving else []
    estimates = []
    for line in lines:
        warn.extend(drop_second_publisher(line, plan))
        warn.extend(check_velocities(line, plan))
        same = drop_repeats(line, plan)
        update_ns = to_controller_clock(line, same, joints.coarse_tick_ns > 0, plan)
        measure_period(line, update_ns, plan)
        warn.extend(find_gaps(line, cfg.gap_periods, plan))
        part = states.part(line.cols, alone=len(lines) == 1)
        estimates.append(estimate_line(line, tw, part, cfg, plan))
        states.put(line.cols, part)
    valid = _mark_invalid(states, estimates, tw, t_joints)
    warn.extend(_unused_wrench(tw, valid, span, lines))
    return _assemble(wrench, joint_names, states, valid, lines, estimates, cfg)


def _settings(
    settings: FrameSettings | None,
    gap_periods: float,
    accel_window_s: float | None,
    accel_order: int | None,
) -> FrameSettings:
    """``settings``, or the settings given one by one (not both)."""
    if settings is None:
        return FrameSettings(gap_periods, accel_window_s, accel_order)
    if (gap_periods, accel_window_s, accel_order) != (5.0, None, None):
        raise TypeError(
            "build_frames: give settings or gap_periods, accel_window_s and accel_order, not both"
        )
    return settings


@dataclass
class LineEstimate:
    """What :func:`estimate_line` found on one time line.

    Attributes
    ----------
    valid : ndarray, shape (N,), bool
        The wrench samples inside one of its segments.
    filters : dict of str to JointFilter
        Per joint, its filter (none when no segment was filtered).
    still_ns : int
        Time where every joint of it was still, ns.
    steps_ns : dict of str to ndarray of int64
        Per joint, the instants of its acceleration steps, ns.
    kinks_ns : list of ndarray of int64
        Per segment with any, the instants of its kinks, ns.
    """

    valid: NDArray[np.bool_]
    filters: dict[str, JointFilter] = field(default_factory=dict)
    still_ns: int = 0
    steps_ns: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    kinks_ns: list[NDArray[np.int64]] = field(default_factory=list)

    def add_junctions(
        self, names: list[str], found: Junctions, t0: float, period_ns: float
    ) -> None:
        """A segment's steps and kinks (grid positions, its grid from ``t0``, ns), in ns."""
        for c, jn in enumerate(names):
            if len(found.steps[c]):
                at = np.round(t0 + found.steps[c] * period_ns).astype(np.int64)
                self.steps_ns[jn] = np.concatenate((self.steps_ns.get(jn, at[:0]), at))
        if len(found.kinks):
            self.kinks_ns.append(np.round(t0 + found.kinks * period_ns).astype(np.int64))


def estimate_line(
    line: TimeLine,
    tw: NDArray[np.int64],
    out: JointStates,
    cfg: FrameSettings,
    plan: FramePlan | None,
) -> LineEstimate:
    """A time line's joint states on the wrench clock ``tw`` (N,), into ``out`` (N, J): each
    gap-free segment onto its uniform grid, filtered, and onto the wrench samples within
    it (:func:`_estimate_segment`). The filters are the plan's in a block of a long session,
    else chosen on the longest segment (:func:`_choose`)."""
    est = LineEstimate(np.zeros(len(tw), bool))
    chosen = None if plan is None else [plan.filters[jn] for jn in line.names]
    segs = line.segments
    for i in sorted(range(len(segs)), key=lambda i: segs[i][0] - segs[i][1]):  # longest first
        a, b = segs[i]
        seg = segment_on_grid(
            line.t[a:b], line.q[a:b], line.dq[a:b], line.anchors_ns[i], line.period_ns, tw
        )
        if seg is None:
            continue
        if chosen is None:
            chosen = _choose(seg, line.period_ns * 1e-9, cfg.accel_window_s, cfg.accel_order)
        _estimate_segment(seg, chosen, line, tw, out, est)
    if chosen is not None:
        est.filters = dict(zip(line.names, chosen, strict=True))
    return est


def _estimate_segment(
    seg: Segment,
    filters: list[JointFilter],
    line: TimeLine,
    tw: NDArray[np.int64],
    out: JointStates,
    est: LineEstimate,
) -> None:
    """One segment (its positions on its grid, (n_u, J)) filtered (:func:`_filter_segment`)
    and put onto the wrench samples ``tw[seg.lo:seg.hi]``: rows of ``out`` (N, J); the
    frames near an acceleration step take its side (:func:`side_of_step`). Its stillness,
    steps and kinks are added to ``est``."""
    period_ns = line.period_ns
    acc, vel_u, still, found = _filter_segment(
        seg.qu, period_ns * 1e-9, filters, not line.message_velocity
    )
    est.still_ns += int(still.sum() * period_ns)
    est.add_junctions(line.names, found, seg.tu[0], period_ns)
    seg.to_wrench_clock(acc, vel_u, tw, out)
    lo, hi = seg.lo, seg.hi
    # every step of the time line, for each joint searched (one whose own evidence missed
    # a step has the same acceleration either side of it, or nearly)
    searched = [c for c, f in enumerate(filters) if f.adaptive and not f.coarse_quantum]
    union, spread = _union(found, searched)
    for c in range(len(line.names)):
        side_of_step(
            tw[lo:hi],
            out.ddq[lo:hi, c],
            seg.tu,
            acc[:, c],
            union if c in searched else found.steps[c],
            period_ns,
            spread if c in searched else found.spread[c],
            out.dq[lo:hi, c] if vel_u is not None else None,
            vel_u[:, c] if vel_u is not None else None,
        )
    est.valid[lo:hi] = True


def _union(found: Junctions, cols: list[int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The steps of the columns ``cols`` together (ascending), with their spreads."""
    if not cols:
        return np.zeros(0), np.zeros(0)
    at = np.concatenate([found.steps[c] for c in cols])
    sd = [found.spread[c] if len(found.spread[c]) else np.zeros(len(found.steps[c])) for c in cols]
    steps, first = np.unique(at, return_index=True)
    return steps, np.concatenate(sd)[first]


def _mark_invalid(
    states: JointStates,
    estimates: list[LineEstimate],
    tw: NDArray[np.int64],
    t_joints: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """The rows (N,) inside a segment of every time line; the others' states set to NaN.

    Raises
    ------
    ReaderError
        No row is.
    """
    valid = np.ones(len(tw), bool)
    for est in estimates:
        valid &= est.valid
    states.q[~valid] = np.nan
    states.dq[~valid] = np.nan
    states.ddq[~valid] = np.nan
    if not valid.any():
        raise ReaderError(
            "no wrench sample falls inside the joint states' time range (wrench "
            f"{_span(tw)}, joints {_span(t_joints)}): do the recordings overlap in time?"
        )
    return valid


def _periods_s(lines: list[TimeLine]) -> list[float]:
    """Each time line's period, s (a zero for none)."""
    return [line.period_ns * 1e-9 for line in lines] or [0.0]


def _unused_wrench(
    tw: NDArray[np.int64],
    valid: NDArray[np.bool_],
    span: tuple[int, int],
    lines: list[TimeLine],
) -> list[str]:
    """The warning on the wrench samples (N,) not analyzed: before the first or after the
    last joint state by more than a period (less is the normal start-up offset of two
    streams), or in a gap."""
    first = max([span[0]] + [int(line.t[0]) for line in lines])
    last = min([span[1]] + [int(line.t[-1]) for line in lines])
    tol = max(_periods_s(lines)) * 1e9
    edge = (tw < first - tol) | (tw > last + tol)
    n_out = int((~valid & (edge | (tw >= first) & (tw <= last))).sum())
    if not n_out:
        return []
    return [
        f"{n_out} wrench samples lie outside the joint states (before the first, "
        "after the last, or in a gap) and are not analyzed"
    ]


def _assemble(
    wrench: WrenchStream,
    joint_names: list[str],
    states: JointStates,
    valid: NDArray[np.bool_],
    lines: list[TimeLine],
    estimates: list[LineEstimate],
    cfg: FrameSettings,
) -> Frames:
    """The :class:`Frames` of the time lines and their estimates."""
    filters: dict[str, JointFilter] = {}
    steps_ns: dict[str, NDArray[np.int64]] = {}
    kinks_ns: list[NDArray[np.int64]] = []
    for est in estimates:
        filters.update(est.filters)
        steps_ns.update(est.steps_ns)
        kinks_ns += est.kinks_ns
    accel = AccelFilter(
        cfg.mode,
        filters,
        min((est.still_ns * 1e-9 for est in estimates), default=0.0),
        steps_ns=steps_ns,
        kinks_ns=np.sort(np.concatenate(kinks_ns)) if kinks_ns else np.zeros(0, np.int64),
    )
    return Frames(
        list(joint_names),
        wrench.t_ns,
        wrench.wrench,
        states.q,
        states.dq,
        states.ddq,
        valid,
        accel,
        "message" if all(line.message_velocity for line in lines) else "savitzky-golay",
        max(_periods_s(lines)),
        sum(len(line.segments) - 1 for line in lines),
        [describe(line) for line in lines],
        {line.key: line.period_ns for line in lines},
        {line.key: line.n_republished for line in lines},
        {line.key: line.retimed for line in lines if line.retimed is not None},
        {line.key: line.unfollowed for line in lines if line.unfollowed is not None},
    )


def _span(t: NDArray[np.int64]) -> str:
    return f"{int(t[0])}…{int(t[-1])} ns" if len(t) else "empty"


def _choose(
    seg: Segment, p_s: float, window_s: float | None, order: int | None
) -> list[JointFilter]:
    """Each column's filter: chosen from the data on the segment's uniform grid (the message
    values give the encoder's quantum; the grid's interpolation weights, how the noise was
    shaped), or the fixed window (``--accel-window``)."""
    qu = seg.qu
    steps = [quantum(seg.q_j[: 1 << 16, c]) for c in range(qu.shape[1])]
    grid = np.round(seg.tu[: 1 << 15]).astype(np.int64)
    _, u = interp_weights(seg.ts, grid)
    beta = float(np.mean(u * (1.0 - u))) if len(u) else 0.0
    out: list[JointFilter | None] = [None] * qu.shape[1]

    def column(c: int) -> None:
        x = np.ascontiguousarray(qu[:, c])  # (differences of a strided column cost 3×)
        out[c] = (
            choose_filter(x, p_s, step=steps[c], beta=beta)
            if window_s is None
            else fixed_filter(x, p_s, window_s, order or 3, steps[c], beta)
        )

    _per_column(column, qu)
    return [f for f in out if f is not None]


THREADED_FROM = 1 << 17  # samples per column from which columns go to threads


def _per_column(fn: Callable[[int], None], qu: NDArray[np.float64]) -> None:
    """``fn(c)`` for every column of ``qu``: on threads for long segments, where the FFTs
    (which let go of the interpreter) outweigh a thread's start."""
    if qu.shape[0] >= THREADED_FROM:
        run_blocks(fn, range(qu.shape[1]))
    else:
        for c in range(qu.shape[1]):
            fn(c)


#: a joint is still where its acceleration's RMS over a window is within this many of its
#: noise's standard deviations (a χ² over the window's few degrees of freedom: 6.25 times
#: its mean; no still window of ten 12 s draws in the tests is refused)
STILL_RMS = 2.5


def _within_noise(a: NDArray[np.float64], sd: NDArray[np.float64], w: int) -> NDArray[np.bool_]:
    """Where ``a`` (n,) is noise of standard deviation ``sd`` (n,): its RMS in units of
    ``sd`` over the centred ``w`` samples (fewer at the ends) is at most :data:`STILL_RMS`.
    A test over the window, not of each sample: one sample beyond 3σ broke a run of still
    samples before, and no single sample hides a motion from it."""
    z2 = np.square(a / sd)
    c = np.concatenate(([0.0], np.cumsum(z2)))
    n, h = len(a), w // 2
    res: NDArray[np.bool_] = np.empty(n, bool)
    inner = max(n - 2 * h, 0)  # windows of w samples: sums of slices, no gather
    np.less_equal(
        c[2 * h + 1 : 2 * h + 1 + inner] - c[:inner],
        STILL_RMS**2 * (2 * h + 1),
        out=res[h : h + inner],
    )
    i = np.concatenate((np.arange(min(h, n)), np.arange(max(h + inner, min(h, n)), n)))
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h + 1, n)  # the shorter ones at the ends
    res[i] = (c[hi] - c[lo]) <= STILL_RMS**2 * (hi - lo)
    return res


def noise_gain(n: int, window: int, order: int, deriv: int, delta: float) -> NDArray[np.float64]:
    """How :func:`savgol_filter`'s ``deriv``-th derivative of ``n`` samples amplifies white
    noise at each output (n,): the centred taps' norm inside, each edge row's own (larger,
    the fit is extrapolated there) within ``window // 2`` of either end."""
    g = np.full(n, float(np.linalg.norm(savgol_coeffs(window, order, deriv, delta))))
    h = window // 2
    if h:
        g[:h] = np.linalg.norm(edge_rows(window, order, deriv, delta, False), axis=1)
        g[n - h :] = np.linalg.norm(edge_rows(window, order, deriv, delta, True), axis=1)
    return g


def _filter_segment(
    qu: NDArray[np.float64], p_s: float, filters: list[JointFilter], want_velocity: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.bool_], Junctions]:
    """Accelerations (and velocities) of one gap-free segment ``qu`` (n, J) on its uniform
    grid, each column with its own filter (:func:`_filter_column`; columns on threads: the
    FFTs let go of the interpreter).
    Near an acceleration step (a trapezoidal profile's start, cruise or stop) no window
    crosses it: see :mod:`ftlog.timeline.accel_steps`.
    Returns (ddq, dq or None, still (n,): every joint still, the junctions found (grid
    positions))."""
    n_u = qu.shape[0]
    acc = np.zeros_like(qu)
    vel = np.zeros_like(qu) if want_velocity else None
    quiet_all = np.zeros((qu.shape[1], n_u), bool)  # by joint: the reduction below is fast
    half = steps_half(p_s)
    pooled, found = _junctions(qu, filters, half)
    # every step of the time line (a move's joints step together: a joint whose own
    # evidence missed one is still one quadratic on either side of it)
    union = _union(found, pooled)[0]

    def column(c: int) -> None:
        x = np.ascontiguousarray(qu[:, c])  # (differences of a strided column cost 3×)
        kinks = found.kinks if c in pooled else None
        pieces = union if c in pooled else found.steps[c]
        a, v, quiet = _filter_column(
            x, p_s, filters[c], found.steps[c], kinks, half, want_velocity, pieces
        )
        acc[:, c] = a
        if vel is not None and v is not None:
            vel[:, c] = v
        quiet_all[c] = quiet

    _per_column(column, qu)
    still: NDArray[np.bool_] = np.logical_and.reduce(quiet_all, axis=0)
    return acc, vel, still, found


def _junctions(
    qu: NDArray[np.float64], filters: list[JointFilter], half: int
) -> tuple[list[int], Junctions]:
    """The steps and kinks of a segment's joints ``qu`` (n, J), found together (a move
    starts and stops every joint at once): not where the window was fixed, nor for a coarse
    encoder (its error is no white noise). Returns the columns searched, and the junctions
    of every column (none for the others)."""
    nj = qu.shape[1]
    pooled = [c for c, f in enumerate(filters) if f.adaptive and not f.coarse_quantum]
    steps: list[NDArray[np.float64]] = [np.zeros(0)] * nj
    spread: list[NDArray[np.float64]] = [np.zeros(0)] * nj
    kinks = np.zeros(0)
    if pooled:
        found = find_junctions(qu[:, pooled], np.array([filters[c].noise for c in pooled]), half)
        spreads = found.spread or [np.zeros(0)] * len(found.steps)
        for c, f, sd in zip(pooled, found.steps, spreads, strict=True):
            steps[c], spread[c] = f, sd
        kinks = found.kinks
    return pooled, Junctions(steps, kinks, spread)


def _filter_column(
    x: NDArray[np.float64],
    p_s: float,
    jf: JointFilter,
    steps: NDArray[np.float64],
    kinks: NDArray[np.float64] | None,
    half: int,
    want_velocity: bool,
    pieces: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.bool_]]:
    """One joint's positions ``x`` (n,) on a uniform grid ``p_s`` apart through its filter
    ``jf``: its acceleration and velocity (n,) (None when not wanted) and where it is still
    (n,). Adaptive filters fit across the joint's ``steps`` and the time line's ``kinks``
    (grid positions; None: not searched for this joint). Zero where the joint is still
    (the acceleration's RMS over the window within :data:`STILL_RMS` of its noise, each
    output's own, see :func:`noise_gain`; the velocity there within three standard
    deviations). Too short for a filter: no acceleration, plain differences."""
    n_u = len(x)
    w = min(jf.window, n_u - (1 - n_u % 2))
    order = jf.order
    while order > 3 and w < min_window(order):
        order -= 2
    if w < min_window(order):
        v0 = (np.gradient(x, p_s) if n_u > 1 else np.zeros(n_u)) if want_velocity else None
        return np.zeros(n_u), v0, np.zeros(n_u, bool)
    whole = np.zeros(n_u, bool)  # the samples of a piece fitted whole (no zeroing there)
    if jf.adaptive:
        ws = [k for k in ladder(jf, n_u) if k >= min_window(order)] or [w]
        a, v = ici_derivatives(
            x,
            p_s,
            order,
            ws,
            jf.noise,
            want_velocity,
            w if w in ws else ws[0],
            jf.coarse_quantum,
            step_distance(n_u, steps) if len(steps) else None,
        )
        if kinks is not None and len(kinks):
            fit_kinks(x, kinks, steps, half, p_s, a, v)
        pieces = steps if pieces is None else pieces
        if len(pieces):  # (first: the fits across the steps only where these are not)
            whole = fit_pieces(x, pieces, jf.noise, half, p_s, a, v)
        if len(steps):
            fit_across(x, steps, half, half, p_s, a, v, whole)
    else:
        a = savgol_filter(x, w, order, deriv=2, delta=p_s)
        v = savgol_filter(x, w, order, deriv=1, delta=p_s) if want_velocity else None
    # a joint whose acceleration is nothing but noise for a whole window: no inertial
    # term from it there (a quantum of 1e-9 is the floor when no noise was measured)
    sig = max(jf.noise, 1e-9)
    quiet = _within_noise(a, sig * noise_gain(n_u, w, order, 2, p_s), w)
    zero = quiet & ~whole  # (a piece fitted whole has a fraction of that noise)
    a[zero] = 0.0
    if want_velocity and v is not None:
        g1 = noise_gain(n_u, w, order, 1, p_s)
        v[zero & (np.abs(v) <= 3 * g1 * sig)] = 0.0
    return a, v, quiet
