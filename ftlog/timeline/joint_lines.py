"""The joints' time lines: the joints each publisher samples together, cleaned and timed.

A JointState topic can carry several publishers (several drivers on one topic, or a second
publisher of the same joints). Each set of joints published together is one time line
(:func:`split_time_lines`); the steps below run on each in turn, every one of them narrowing
or retiming its samples and noting what it found on the :class:`TimeLine`:

1. :func:`drop_second_publisher`: messages of another publisher (one fixed pose scattered
   among the driver's, or poses that leave the motion and come back) dropped
   (:mod:`ftlog.timeline.joint_intruders`).
2. :func:`check_velocities`: the messages' velocities kept only where they follow the
   positions (:mod:`ftlog.timeline.joint_velocity`).
3. :func:`drop_repeats`: a driver's repeats of its controller's last update dropped
   (:mod:`ftlog.timeline.joint_clock`).
4. :func:`to_controller_clock`: stamps that carry the messages' delays put back on the
   controller's clock (:mod:`ftlog.timeline.joint_clock`).
5. :func:`measure_period`: the time line's median period.
6. :func:`find_gaps`: its gap-free segments, and where each one's uniform grid starts.

A long session's blocks take the session's answers from a :class:`FramePlan` instead of
deciding again on their own data (:mod:`ftlog.engine`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.recording import JointStream
from ftlog.io.stamps import repeats
from ftlog.timeline.accel import JointFilter
from ftlog.timeline.joint_clock import regular_times, republished, smoother
from ftlog.timeline.joint_intruders import fixed_pose, intruders
from ftlog.timeline.joint_intruders import steps as joint_steps
from ftlog.timeline.joint_velocity import WINDOW_S, velocities_follow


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
        :func:`~ftlog.timeline.frames.build_frames` for the block after (``next_from_ns``).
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


@dataclass
class TimeLine:
    """The joints one publisher samples together: their samples, and what the steps of
    :mod:`ftlog.timeline.joint_lines` found on them.

    Attributes
    ----------
    topic : str
        The JointState topic (for the warnings).
    names : list of str
        Its joints (J of them), model joints in the frame table's order.
    cols : list of int
        Their columns in the frame table.
    t : ndarray, shape (M,), int64
        The samples' stamps, ns, on the wrench's clock (increasing).
    q, dq : ndarray, shape (M, J)
        Positions and velocities; ``dq`` NaN where the messages carry none.
    message_velocity : bool
        The velocities are taken from the messages (else differentiated from ``q``).
    n_messages : int
        Messages that carried these joints, before any was dropped.
    n_republished : int
        Messages dropped as the driver's repeats (:func:`drop_repeats`).
    retimed : tuple of float, optional
        Put on the controller's clock: the stamps' median and 99th percentile delay, s.
    unfollowed : float, optional
        The messages' velocities do not follow the positions: their misfit.
    period_ns : float
        The median period, ns (:func:`measure_period`).
    segments : list of (int, int)
        The gap-free segments, half-open row ranges of ``t`` (:func:`find_gaps`).
    anchors_ns : list of int
        Per segment, the first instant of its uniform grid, ns.
    """

    topic: str
    names: list[str]
    cols: list[int]
    t: NDArray[np.int64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    message_velocity: bool = field(init=False)
    n_messages: int = field(init=False)
    n_republished: int = 0
    retimed: tuple[float, float] | None = None
    unfollowed: float | None = None
    period_ns: float = 0.0
    segments: list[tuple[int, int]] = field(default_factory=list)
    anchors_ns: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.message_velocity = bool(np.isfinite(self.dq).all())
        self.n_messages = len(self.t)

    @property
    def key(self) -> tuple[str, ...]:
        """Its joints' names: the key of a :class:`FramePlan`'s and the Frames' dicts."""
        return tuple(self.names)

    @property
    def label(self) -> str:
        """Its first joints' names, for one-line messages."""
        return ", ".join(self.names[:4]) + ("…" if len(self.names) > 4 else "")

    def keep(self, rows: NDArray[np.bool_]) -> None:
        """Keep the samples where ``rows`` (M,) is True."""
        self.t, self.q, self.dq = self.t[rows], self.q[rows], self.dq[rows]


def split_time_lines(
    t_ns: NDArray[np.int64], joints: JointStream, moving: list[str], cols: list[int]
) -> list[TimeLine]:
    """Split the model's joints by the messages that carry them: joints published together
    share a time line, each other set has its own (several drivers on one topic).

    Parameters
    ----------
    t_ns : ndarray, shape (M,), int64
        The messages' stamps on the wrench's clock.
    joints : JointStream
        The messages (their stamps are ``t_ns``'s before any clock shift).
    moving : list of str
        The model joints the messages carry (not held fixed).
    cols : list of int
        Their columns in the frame table.

    Returns
    -------
    list of TimeLine
        In the order of their first joint in ``moving``; each with its messages' rows.
    """
    q_j, dq_j = joints.matrices(moving)[:2]
    avail = np.isfinite(q_j)
    if avail.all():  # every message carries every joint: no copies
        return [TimeLine(joints.topic, moving, cols, t_ns, q_j, dq_j)]
    patterns: dict[bytes, list[int]] = {}
    for c in range(q_j.shape[1]):
        patterns.setdefault(np.packbits(avail[:, c]).tobytes(), []).append(c)
    out = []
    for members in patterns.values():
        rows, ci = np.flatnonzero(avail[:, members[0]]), np.asarray(members, np.intp)
        names, where = [moving[c] for c in members], [cols[c] for c in members]
        q, dq = q_j[np.ix_(rows, ci)], dq_j[np.ix_(rows, ci)]
        out.append(TimeLine(joints.topic, names, where, t_ns[rows], q, dq))
    return out


#: the second publishers :func:`drop_second_publisher` looks for, in order: how each is
#: found, and what its messages do
SECOND_PUBLISHERS = (
    (fixed_pose, "carry one and the same pose, scattered among the others"),
    (intruders, "leave the poses before and after them and come back"),
)


def drop_second_publisher(line: TimeLine, plan: FramePlan | None) -> list[str]:
    """Drop the messages of a second publisher of these joints (joint_state_publisher's
    defaults) or glitches: :data:`SECOND_PUBLISHERS`, each on the messages the one before
    left (both start from the messages' steps).

    Returns
    -------
    list of str
        One warning per kind found (none in a block of a long session: the whole
        session's analysis says them).
    """
    notes = []
    step = joint_steps(line.q)
    for find, what in SECOND_PUBLISHERS:
        extra = find(line.q, step)
        if extra.any():
            line.keep(~extra)
            step = joint_steps(line.q)
            line.message_velocity = bool(np.isfinite(line.dq).all())
            if plan is None:
                notes.append(
                    f"{line.topic}: {int(extra.sum())} messages ({line.label}) {what} (a "
                    "second publisher of these joints, such as joint_state_publisher's "
                    "defaults, or glitches): dropped"
                )
    return notes


def check_velocities(line: TimeLine, plan: FramePlan | None) -> list[str]:
    """Stop using the messages' velocities where they are not the positions' derivative
    (:func:`~ftlog.timeline.joint_velocity.velocities_follow`; a block takes the session's
    answer): sets ``line.message_velocity`` and ``line.unfollowed``.

    Returns
    -------
    list of str
        The warning, when they do not follow (none in a block).
    """
    if not line.message_velocity:
        return []
    follow, misfit = (
        velocities_follow(line.t, line.q, line.dq)
        if plan is None
        else (line.key not in plan.unfollowed, 0.0)
    )
    if follow:
        return []
    line.message_velocity = False
    line.unfollowed = misfit
    if plan is not None:
        return []
    return [
        f"{line.topic}: the messages' velocities ({line.label}) do not follow "
        f"their positions (their integral misses the positions' change by "
        f"{misfit:.0%} over {WINDOW_S:g} s: zeros, or another unit?); "
        "differentiated from the positions instead"
    ]


def drop_repeats(line: TimeLine, plan: FramePlan | None) -> NDArray[np.bool_]:
    """Drop a driver's repeats of the controller's last update (no new samples,
    :func:`~ftlog.timeline.joint_clock.republished`; a block takes the session's answer and
    period): sets ``line.n_republished``.

    Returns
    -------
    ndarray, shape (M,), bool
        Of the messages kept: each repeats the positions of the one before.
    """
    same = repeats(line.q)
    drop = (
        republished(line.t, line.q, same=same)
        if plan is None
        else republished(
            line.t, line.q, plan.period_ns.get(line.key), line.key in plan.republished, same
        )
    )
    if drop.any():
        line.keep(~drop)
        same = repeats(line.q)
    line.n_republished = int(drop.sum())
    return same


def to_controller_clock(
    line: TimeLine, same: NDArray[np.bool_], coarse: bool, plan: FramePlan | None
) -> float | None:
    """Put stamps that carry the messages' delays on the controller's clock
    (:func:`~ftlog.timeline.joint_clock.regular_times`), where that makes the motion
    smoother or the stamps are a coarse clock's (spread over their runs, they are on no
    controller's clock); a block does as the session did. Sets ``line.retimed``.

    Parameters
    ----------
    same : ndarray, shape (M,), bool
        Each message repeats the one before (:func:`drop_repeats`).
    coarse : bool
        The reader spread the runs of equal stamps of a coarse clock.

    Returns
    -------
    float or None
        The controller's update period fitted, ns, when the stamps were replaced.
    """
    if plan is not None and line.key not in plan.retimed:
        return None
    clock, fitted_ns, keep = regular_times(
        line.t, ~same, None if plan is None else plan.period_ns.get(line.key)
    )
    if not (plan is not None or coarse or smoother(line.t, clock, line.q, keep)):
        return None
    delays = (line.t - clock) * 1e-9
    line.retimed = (float(np.median(delays)), float(np.percentile(delays, 99)))
    line.t = clock
    line.keep(keep)
    return fitted_ns


def measure_period(line: TimeLine, update_ns: float | None, plan: FramePlan | None) -> None:
    """Set ``line.period_ns``: the controller's update period where the stamps were put on
    its clock, else the median interval (a block takes the session's period).

    Raises
    ------
    ReaderError
        Fewer than four samples are left.
    """
    if line.t.size < 4:
        raise ReaderError(
            f"{line.topic}: fewer than four usable JointState messages for {line.label}"
        )

    def median() -> float:  # (only when needed: a long time line's costs)
        return float(np.median(np.diff(line.t)))

    period = (update_ns or median()) if plan is None else plan.period_ns.get(line.key, 0.0)
    line.period_ns = period or median()


def find_gaps(line: TimeLine, gap_periods: float, plan: FramePlan | None) -> list[str]:
    """Cut the time line at intervals over ``gap_periods`` periods: sets ``line.segments``
    and ``line.anchors_ns`` (each segment's first sample; in a block of a long session the
    first segment continues the session's, and the plan's anchor moves on to the segment
    the next block starts in).

    Returns
    -------
    list of str
        The warning, when there are gaps.
    """
    tj, max_gap = line.t, gap_periods * line.period_ns
    cuts = np.flatnonzero(np.diff(tj) > max_gap) + 1
    bounds = np.concatenate(([0], cuts, [len(tj)]))
    line.segments = [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
    line.anchors_ns = starts = [int(tj[a]) for a, _ in line.segments]
    if plan is not None:
        key = line.key
        prev = plan.last_ns.get(key)
        if prev is not None and tj[0] - prev <= max_gap:
            starts[0] = min(plan.anchor_ns.get(key, starts[0]), starts[0])
        nxt = int(np.searchsorted(tj, plan.next_from_ns))
        if nxt > 0:
            plan.last_ns[key] = int(tj[nxt - 1])
        plan.anchor_ns[key] = max(
            (s for s in starts if s <= int(tj[min(nxt, len(tj) - 1)])), default=starts[0]
        )
    if len(line.segments) == 1:
        return []
    return [
        f"{line.topic}: {len(line.segments) - 1} gaps longer than {gap_periods:g} periods "
        f"({line.label}); frames inside them are not interpolated"
    ]


def describe(line: TimeLine) -> str:
    """One line on the time line: its messages, repeats, rate, velocities and timing."""
    repeated = (
        f" ({line.n_republished} repeat the update before: republished by the driver, dropped)"
        if line.n_republished
        else ""
    )
    timing = ""
    if line.retimed is not None:
        med, p99 = line.retimed
        timing = (
            f"; stamped late by {med * 1e3:.2f} ms (median; 99th percentile "
            f"{p99 * 1e3:.2f} ms): timed on the controller's clock"
        )
    return (
        f"{line.label}: {line.n_messages} messages{repeated}, {1e9 / line.period_ns:.4g} Hz, "
        "velocities "
        + ("from the messages" if line.message_velocity else "differentiated")
        + (" (the messages' do not follow their positions)" if line.unfollowed is not None else "")
        + timing
    )
