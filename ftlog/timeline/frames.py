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
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import polars as pl
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.recording import JointStream, WrenchStream
from ftlog.io.stamps import repeats
from ftlog.parallel import block_size, run_blocks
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
    side_of_step,
)
from ftlog.timeline.accel_steps import distance as step_distance
from ftlog.timeline.accel_steps import half_width as steps_half
from ftlog.timeline.joint_clock import regular_times, republished, smoother
from ftlog.timeline.joint_intruders import fixed_pose, intruders
from ftlog.timeline.joint_intruders import steps as joint_steps
from ftlog.timeline.joint_velocity import WINDOW_S, velocities_follow
from ftlog.timeline.savgol import edge_rows, savgol_coeffs, savgol_filter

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


@dataclass
class FramePlan:
    """What a block of a long session takes from the whole session instead of its own data
    (:mod:`ftlog.engine`): each joint's filter, each time line's period, and the start of
    the gap-free segment each time line is in, so that a block's uniform grid is the
    session's own.

    Attributes
    ----------
    filters : dict of str to JointFilter
        Per moving joint (chosen on the session's head).
    period_ns : dict of tuple of str to float
        Per time line (its joints' names), the median joint period.
    anchor_ns : dict of tuple of str to int
        Per time line, the first sample of the segment the next block starts in; updated by
        :func:`build_frames` for the block after (``next_from_ns``).
    next_from_ns : int
        The next block's first joint stamps are at or after this.
    republished, retimed : set of tuple of str
        The time lines whose driver republishes, and those put on the controller's clock
        (:mod:`ftlog.timeline.joint_clock`).
    unfollowed : set of tuple of str
        The time lines whose messages' velocities are differentiated instead
        (:mod:`ftlog.timeline.joint_velocity`).
    """

    filters: dict[str, JointFilter]
    period_ns: dict[tuple[str, ...], float]
    anchor_ns: dict[tuple[str, ...], int] = field(default_factory=dict)
    #: per time line, the last sample before ``next_from_ns`` (a gap after it starts a segment)
    last_ns: dict[tuple[str, ...], int] = field(default_factory=dict)
    next_from_ns: int = 0
    #: the time lines whose repeated messages are dropped (the session's answer)
    republished: set[tuple[str, ...]] = field(default_factory=set)
    #: the time lines put on the controller's clock (the session's answer)
    retimed: set[tuple[str, ...]] = field(default_factory=set)
    #: the time lines whose messages' velocities are not used (the session's answer)
    unfollowed: set[tuple[str, ...]] = field(default_factory=set)


INTERP_BLOCKS = (8192, 32_768)  # rows per block on one thread (cache-sized), on several


def _weights(
    t: NDArray[np.int64] | NDArray[np.float64],
    t_out: NDArray[np.int64],
    period: float | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Interpolation indices ``k`` and weights ``w`` (len(t_out),): ``y(t_out) = y[k-1] (1-w)
    + y[k] w``. A uniform ``t`` (``period`` given) needs no search."""
    if period is not None:
        k = np.floor((t_out - t[0]) / period).astype(np.intp) + 1
        np.clip(k, 1, len(t) - 1, out=k)
    else:
        k = np.clip(np.searchsorted(t, t_out, side="right"), 1, len(t) - 1)
    w = (t_out - t[k - 1]) / (t[k] - t[k - 1]).astype(np.float64)
    return k, w


def _apply(
    y: NDArray[np.float64],
    k: NDArray[np.intp],
    w: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """``out = y[k-1] + w (y[k] - y[k-1])`` for the rows of ``y`` (M, J) (row-major), into
    ``out`` (n, J) (contiguous). ``take`` with ``clip`` (k is in range): fancy indexing
    would cost twice as much."""
    km = k - 1
    np.take(y, km, axis=0, out=out, mode="clip")
    step = np.take(y, k, axis=0, mode="clip")
    step -= out
    step *= w[:, None]
    out += step


class _Segment:
    """One gap-free stretch of joint samples: its positions on a uniform grid (for the filter)
    and, once filtered, everything put onto the wrench clock. Both go block by block, and the
    blocks are independent (threads may share them)."""

    def __init__(
        self,
        q_j: NDArray[np.float64],
        dq_j: NDArray[np.float64],
        ts: NDArray[np.int64],
        tu: NDArray[np.float64],
        period_ns: float,
    ) -> None:
        # row-major: the interpolation takes whole rows (the decoder's arrays are by column)
        q_j, dq_j = np.ascontiguousarray(q_j), np.ascontiguousarray(dq_j)
        self.q_j, self.dq_j, self.ts, self.tu, self.period_ns = q_j, dq_j, ts, tu, period_ns
        self.block = block_size(*INTERP_BLOCKS)
        self.qu = np.empty((len(tu), q_j.shape[1]))
        self.acc = self.qu
        self.vel_u: NDArray[np.float64] | None = None  # None: the messages' velocities

    def filtered(self, acc: NDArray[np.float64], vel_u: NDArray[np.float64] | None) -> None:
        """Set the filter's accelerations (and velocities, when the messages have none)."""
        self.acc, self.vel_u = acc, vel_u

    def to_grid(self, u0: int) -> None:
        """Rows ``[u0, u0 + self.block)`` of the positions on the uniform grid."""
        u1 = min(len(self.tu), u0 + self.block)
        t = self.tu[u0:u1]
        _apply(self.q_j, *_weights(self.ts, t), self.qu[u0:u1])  # type: ignore[arg-type]

    def onto(
        self,
        tw: NDArray[np.int64],
        hi: int,
        q: NDArray[np.float64],
        dq: NDArray[np.float64],
        ddq: NDArray[np.float64],
        s0: int,
    ) -> None:
        """Rows ``[s0, min(hi, s0 + self.block))`` of ``q``, ``dq`` and ``ddq``."""
        s1 = min(hi, s0 + self.block)
        t_blk = tw[s0:s1]
        if len(self.ts) > 1:
            kj, wj = _weights(self.ts, t_blk)
            _apply(self.q_j, kj, wj, q[s0:s1])
            if self.vel_u is None:
                _apply(self.dq_j, kj, wj, dq[s0:s1])
        else:
            q[s0:s1] = self.q_j[0]
            dq[s0:s1] = self.dq_j[0]
        if len(self.tu) > 1:
            ku, wu = _weights(self.tu, t_blk, self.period_ns)
            _apply(self.acc, ku, wu, ddq[s0:s1])
            if self.vel_u is not None:
                _apply(self.vel_u, ku, wu, dq[s0:s1])
        else:
            ddq[s0:s1] = self.acc[0]
            if self.vel_u is not None:
                dq[s0:s1] = self.vel_u[0]


def _segments(t: NDArray[np.int64], max_gap_ns: float) -> list[tuple[int, int]]:
    cuts = np.flatnonzero(np.diff(t) > max_gap_ns) + 1
    bounds = np.concatenate(([0], cuts, [len(t)]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


@dataclass
class _Group:
    """Joints sampled on one time line (one publisher): model columns, stamps, states."""

    cols: list[int]
    t: NDArray[np.int64]
    q: NDArray[np.float64]  # (M, len(cols))
    dq: NDArray[np.float64]
    message_velocity: bool


def _groups(
    t: NDArray[np.int64], q_j: NDArray[np.float64], dq_j: NDArray[np.float64]
) -> list[_Group]:
    """Split the model's joints by the messages that carry them: joints published together
    share a time line, each other set has its own (several drivers on one topic)."""
    avail = np.isfinite(q_j)
    if avail.all():
        cols = list(range(q_j.shape[1]))
        return [_Group(cols, t, q_j, dq_j, bool(np.isfinite(dq_j).all()))]
    patterns: dict[bytes, list[int]] = {}
    for c in range(q_j.shape[1]):
        patterns.setdefault(np.packbits(avail[:, c]).tobytes(), []).append(c)
    out = []
    for cols in patterns.values():
        rows = np.flatnonzero(avail[:, cols[0]])
        ci = np.asarray(cols, np.intp)
        qg, dqg = q_j[np.ix_(rows, ci)], dq_j[np.ix_(rows, ci)]
        out.append(_Group(cols, t[rows], qg, dqg, bool(np.isfinite(dqg).all())))
    return out


def _choose(
    seg: _Segment, p_s: float, window_s: float | None, order: int | None
) -> list[JointFilter]:
    """Each column's filter: chosen from the data on the segment's uniform grid (the message
    values give the encoder's quantum; the grid's interpolation weights, how the noise was
    shaped), or the fixed window (``--accel-window``)."""
    qu = seg.qu
    steps = [quantum(seg.q_j[: 1 << 16, c]) for c in range(qu.shape[1])]
    grid = np.round(seg.tu[: 1 << 15]).astype(np.int64)
    _, u = _weights(seg.ts, grid)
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
    grid, each column with its own filter (columns on threads: the FFTs let go of the
    interpreter); zero where the joint is still (the acceleration's RMS over the window
    within :data:`STILL_RMS` of its noise, each output's own, see :func:`noise_gain`; the
    velocity there within three standard deviations).
    Near an acceleration step (a trapezoidal profile's start, cruise or stop) no window
    crosses it: see :mod:`ftlog.timeline.accel_steps`.
    Returns (ddq, dq or None, still (n,): every joint still, the junctions found (grid
    positions))."""
    n_u = qu.shape[0]
    acc = np.zeros_like(qu)
    vel = np.zeros_like(qu) if want_velocity else None
    quiet_all = np.zeros((qu.shape[1], n_u), bool)  # by joint: the reduction below is fast
    # the joints' steps and kinks, found together (a move starts and stops every joint at
    # once); not where the window was fixed, nor for a coarse encoder (its error is no
    # white noise)
    half = steps_half(p_s)
    pooled = [c for c, f in enumerate(filters) if f.adaptive and not f.coarse_quantum]
    steps: list[NDArray[np.float64]] = [np.zeros(0)] * qu.shape[1]
    spread: list[NDArray[np.float64]] = [np.zeros(0)] * qu.shape[1]
    kinks = np.zeros(0)
    if pooled:
        found = find_junctions(qu[:, pooled], np.array([filters[c].noise for c in pooled]), half)
        spreads = found.spread or [np.zeros(0)] * len(found.steps)
        for c, f, sd in zip(pooled, found.steps, spreads, strict=True):
            steps[c], spread[c] = f, sd
        kinks = found.kinks

    def column(c: int) -> None:
        jf = filters[c]
        w = min(jf.window, n_u - (1 - n_u % 2))
        order = jf.order
        while order > 3 and w < min_window(order):
            order -= 2
        x = np.ascontiguousarray(qu[:, c])
        if w < min_window(order):  # too short to filter: no acceleration, plain differences
            if vel is not None:
                vel[:, c] = np.gradient(x, p_s) if n_u > 1 else 0.0
            return
        if jf.adaptive:
            ws = [k for k in ladder(jf, n_u) if k >= min_window(order)] or [w]
            found = steps[c]
            a, v = ici_derivatives(
                x,
                p_s,
                order,
                ws,
                jf.noise,
                vel is not None,
                w if w in ws else ws[0],
                jf.coarse_quantum,
                step_distance(n_u, found) if len(found) else None,
            )
            if len(kinks) and c in pooled:
                fit_kinks(x, kinks, found, half, p_s, a, v)
            if len(found):
                fit_across(x, found, half, half, p_s, a, v)
        else:
            a = savgol_filter(x, w, order, deriv=2, delta=p_s)
            v = savgol_filter(x, w, order, deriv=1, delta=p_s) if vel is not None else None
        # a joint whose acceleration is nothing but noise for a whole window: no inertial
        # term from it there (a quantum of 1e-9 is the floor when no noise was measured)
        sig = max(jf.noise, 1e-9)
        quiet = _within_noise(a, sig * noise_gain(n_u, w, order, 2, p_s), w)
        a[quiet] = 0.0
        acc[:, c] = a
        if vel is not None and v is not None:
            g1 = noise_gain(n_u, w, order, 1, p_s)
            v[quiet & (np.abs(v) <= 3 * g1 * sig)] = 0.0
            vel[:, c] = v
        quiet_all[c] = quiet

    _per_column(column, qu)
    still: NDArray[np.bool_] = np.logical_and.reduce(quiet_all, axis=0)
    return acc, vel, still, Junctions(steps, kinks, spread)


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
) -> Frames:
    """Align the joint stream to the wrench clock and estimate accelerations.

    Parameters
    ----------
    wrench, joints : the decoded streams
    joint_names : list of str
        The model's joints, in column order.
    gap_periods : float
        A joint-sample interval longer than this many median periods (of that joint's own
        time line) is a gap.
    accel_window_s : float, optional
        A fixed Savitzky–Golay window, seconds (``--accel-window``); by default each joint's
        order and window are chosen from its own noise and motion (:mod:`ftlog.timeline.accel`).
    warnings : list of str, optional
        Appended to with one line per data problem.
    accel_order : int, optional
        The fixed filter's polynomial order (default 3).
    fixed : dict of str to float, optional
        Joints the recording does not carry, held at a value (``--fixed-joint``).
    plan : FramePlan, optional
        The session's filters, periods and segment starts, for one block of a long
        session (its anchors are moved on for the next block).
    """
    warn = warnings if warnings is not None else []
    fixed = fixed or {}
    moving = [j for j in joint_names if j not in fixed]
    tw = wrench.t_ns
    n, nj = len(tw), len(joint_names)
    q = np.empty((n, nj))
    dq = np.empty((n, nj))
    ddq = np.empty((n, nj))
    valid = np.ones(n, bool)
    for c, j in enumerate(joint_names):
        if j in fixed:
            q[:, c], dq[:, c], ddq[:, c] = fixed[j], 0.0, 0.0
    col_of = [joint_names.index(j) for j in moving]
    filters: dict[str, JointFilter] = {}
    sources: list[str] = []
    msg_v_all = True
    n_gaps = 0
    periods: list[float] = []
    periods_ns: dict[tuple[str, ...], float] = {}
    n_republished: dict[tuple[str, ...], int] = {}
    retimed: dict[tuple[str, ...], tuple[float, float]] = {}  # the stamps' delays, s
    unfollowed: dict[tuple[str, ...], float] = {}
    still_s: list[float] = []  # per time line: seconds where every joint of it is still
    steps_ns: dict[str, NDArray[np.int64]] = {}  # per joint: its acceleration steps
    kinks_ns: list[NDArray[np.int64]] = []  # per segment: its time line's kinks
    first, last = int(tw[0]), int(tw[-1])
    groups = _groups(joints.t_ns, *joints.matrices(moving)[:2]) if moving else []
    for g in groups:
        names = [moving[c] for c in g.cols]
        cols = [col_of[c] for c in g.cols]
        tj, q_j, dq_j = g.t, g.q, g.dq
        label = ", ".join(names[:4]) + ("…" if len(names) > 4 else "")
        key = tuple(names)
        n_msgs = len(tj)
        # a second publisher of these joints (joint_state_publisher's defaults), or glitches
        step = joint_steps(q_j)  # (both tests start from the messages' steps)
        for find, what in (
            (fixed_pose, "carry one and the same pose, scattered among the others"),
            (intruders, "leave the poses before and after them and come back"),
        ):
            extra = find(q_j, step)
            if extra.any():
                tj, q_j, dq_j = tj[~extra], q_j[~extra], dq_j[~extra]
                step = joint_steps(q_j)
                g.message_velocity = bool(np.isfinite(dq_j).all())
                if plan is None:
                    warn.append(
                        f"{joints.topic}: {int(extra.sum())} messages ({label}) {what} (a "
                        "second publisher of these joints, such as joint_state_publisher's "
                        "defaults, or glitches): dropped"
                    )
        if g.message_velocity:  # velocities that are not the positions' derivative: not used
            follow, misfit = (
                velocities_follow(tj, q_j, dq_j)
                if plan is None
                else (key not in plan.unfollowed, 0.0)
            )
            if not follow:
                g.message_velocity = False
                unfollowed[key] = misfit
                if plan is None:
                    warn.append(
                        f"{joints.topic}: the messages' velocities ({label}) do not follow "
                        f"their positions (their integral misses the positions' change by "
                        f"{misfit:.0%} over {WINDOW_S:g} s: zeros, or another unit?); "
                        "differentiated from the positions instead"
                    )
        same = repeats(q_j)
        drop = (
            republished(tj, q_j, same=same)
            if plan is None
            else republished(tj, q_j, plan.period_ns.get(key), key in plan.republished, same)
        )
        if drop.any():  # a driver's repeats of the controller's last update: no new samples
            keep = ~drop
            tj, q_j, dq_j = tj[keep], q_j[keep], dq_j[keep]
            same = repeats(q_j)
        n_republished[key] = int(drop.sum())
        # stamps that carry the messages' delays: the samples on the controller's clock
        update_ns = None
        if plan is None or key in plan.retimed:
            clock, fitted_ns, keep = regular_times(
                tj, ~same, None if plan is None else plan.period_ns.get(key)
            )
            # (stamps of a coarse clock, spread over their runs, are on no controller's clock)
            coarse = joints.coarse_tick_ns > 0
            if plan is not None or coarse or smoother(tj, clock, q_j, keep):
                delays = (tj - clock) * 1e-9
                retimed[key] = (float(np.median(delays)), float(np.percentile(delays, 99)))
                tj, q_j, dq_j = clock[keep], q_j[keep], dq_j[keep]
                update_ns = fitted_ns
        if tj.size < 4:
            raise ReaderError(
                f"{joints.topic}: fewer than four usable JointState messages for {label}"
            )
        period_ns = (
            (update_ns or float(np.median(np.diff(tj))))
            if plan is None
            else plan.period_ns.get(key, 0.0)
        ) or float(np.median(np.diff(tj)))
        periods.append(period_ns * 1e-9)
        periods_ns[key] = period_ns
        segs = _segments(tj, gap_periods * period_ns)
        starts = [int(tj[a]) for a, _ in segs]  # the segments' first samples (grid anchors)
        if plan is not None:
            prev = plan.last_ns.get(key)
            if prev is not None and tj[0] - prev <= gap_periods * period_ns:
                starts[0] = min(plan.anchor_ns.get(key, starts[0]), starts[0])
            nxt = int(np.searchsorted(tj, plan.next_from_ns))
            if nxt > 0:
                plan.last_ns[key] = int(tj[nxt - 1])
            plan.anchor_ns[key] = max(
                (s for s in starts if s <= int(tj[min(nxt, len(tj) - 1)])), default=starts[0]
            )
        if len(segs) > 1:
            warn.append(
                f"{joints.topic}: {len(segs) - 1} gaps longer than {gap_periods:g} periods "
                f"({label}); frames inside them are not interpolated"
            )
        n_gaps += len(segs) - 1
        msg_v_all &= g.message_velocity
        repeated = (
            f" ({n_republished[key]} repeat the update before: republished by the driver, dropped)"
            if n_republished[key]
            else ""
        )
        timing = ""
        if key in retimed:
            med, p99 = retimed[key]
            timing = (
                f"; stamped late by {med * 1e3:.2f} ms (median; 99th percentile "
                f"{p99 * 1e3:.2f} ms): timed on the controller's clock"
            )
        sources.append(
            f"{label}: {n_msgs} messages{repeated}, {1e9 / period_ns:.4g} Hz, velocities "
            + ("from the messages" if g.message_velocity else "differentiated")
            + (" (the messages' do not follow their positions)" if key in unfollowed else "")
            + timing
        )
        one = len(groups) == 1 and cols == list(range(nj))
        qo, dqo, ddqo = (q, dq, ddq) if one else (np.empty((n, len(cols))) for _ in range(3))
        vg = np.zeros(n, bool)
        p_s = period_ns * 1e-9
        chosen: list[JointFilter] | None = None
        still_ns = 0
        # the filter is chosen on the longest gap-free segment
        if plan is not None:
            chosen = [plan.filters[jn] for jn in names]
        for a, b in sorted(segs, key=lambda ab: ab[0] - ab[1]):
            ts = tj[a:b]
            if b - a < 2:
                continue
            lo = int(np.searchsorted(tw, ts[0], side="left"))
            hi = int(np.searchsorted(tw, ts[-1], side="right"))
            if hi <= lo:
                continue
            # the filter works on a uniform grid at the median period, from the segment's
            # first sample (in a block of a long session: from the session's segment's)
            anchor = starts[segs.index((a, b))]
            k0 = -(-int(ts[0] - anchor) // round(period_ns)) if anchor < ts[0] else 0
            while k0 > 0 and anchor + (k0 - 1) * period_ns >= ts[0]:
                k0 -= 1
            while anchor + k0 * period_ns < ts[0]:
                k0 += 1
            n_u = int((ts[-1] - anchor) // period_ns) + 1 - k0
            if n_u < 1:
                continue
            tu = np.asarray(anchor + (k0 + np.arange(n_u)) * period_ns, np.float64)
            seg = _Segment(q_j[a:b], dq_j[a:b], ts, tu, period_ns)
            run_blocks(seg.to_grid, range(0, n_u, seg.block))
            if chosen is None:
                chosen = _choose(seg, p_s, accel_window_s, accel_order)
            acc, vel_u, still, found = _filter_segment(seg.qu, p_s, chosen, not g.message_velocity)
            still_ns += int(still.sum() * period_ns)

            for c, jn in enumerate(names):
                if len(found.steps[c]):
                    at = np.round(tu[0] + found.steps[c] * period_ns).astype(np.int64)
                    steps_ns[jn] = np.concatenate((steps_ns.get(jn, at[:0]), at))
            if len(found.kinks):
                kinks_ns.append(np.round(tu[0] + found.kinks * period_ns).astype(np.int64))
            # onto the wrench clock, a block of frames at a time (bounded temporaries)
            seg.filtered(acc, vel_u)
            run_blocks(partial(seg.onto, tw, hi, qo, dqo, ddqo), range(lo, hi, seg.block))
            for c in range(len(names)):
                side_of_step(
                    tw[lo:hi],
                    ddqo[lo:hi, c],
                    tu,
                    acc[:, c],
                    found.steps[c],
                    period_ns,
                    found.spread[c],
                )
            vg[lo:hi] = True
        for c, jn in enumerate(names):
            if chosen is not None:
                filters[jn] = chosen[c]
        if not one:
            q[:, cols], dq[:, cols], ddq[:, cols] = qo, dqo, ddqo
        valid &= vg
        still_s.append(still_ns * 1e-9)
        first, last = max(first, int(tj[0])), min(last, int(tj[-1]))
    if not groups:
        periods.append(0.0)
    q[~valid] = np.nan
    dq[~valid] = np.nan
    ddq[~valid] = np.nan
    if not valid.any():
        raise ReaderError(
            "no wrench sample falls inside the joint states' time range (wrench "
            f"{_span(tw)}, joints {_span(joints.t_ns)}): do the recordings overlap in time?"
        )
    # samples before the first or after the last joint state by less than a period are the
    # normal start-up offset of two streams; anything more is data the analysis cannot use
    tol = max(periods) * 1e9
    edge = (tw < first - tol) | (tw > last + tol)
    n_out = int((~valid & (edge | (tw >= first) & (tw <= last))).sum())
    if n_out:
        warn.append(
            f"{n_out} wrench samples lie outside the joint states (before the first, "
            "after the last, or in a gap) and are not analyzed"
        )
    mode = "auto" if accel_window_s is None else "fixed"
    return Frames(
        list(joint_names),
        tw,
        wrench.wrench,
        q,
        dq,
        ddq,
        valid,
        AccelFilter(
            mode,
            filters,
            min(still_s, default=0.0),
            steps_ns=steps_ns,
            kinks_ns=np.sort(np.concatenate(kinks_ns)) if kinks_ns else np.zeros(0, np.int64),
        ),
        "message" if msg_v_all else "savitzky-golay",
        max(periods),
        n_gaps,
        sources,
        periods_ns,
        n_republished,
        retimed,
        unfollowed,
    )


def _span(t: NDArray[np.int64]) -> str:
    return f"{int(t[0])}…{int(t[-1])} ns" if len(t) else "empty"
