"""When the joint states were sampled: a driver's repeats of its controller's last update
dropped, and stamps that carry the messages' delays put back on the controller's clock.

Robot controllers sample their joints on a clock of their own, at a fixed period; the
stamps a recording holds are often another's:

- **Republishing.** Many drivers publish ``JointState`` at a rate of their own and fill
  each message with the controller's latest update (sample and hold): at 79 Hz over a
  40 Hz controller, about every other message repeats the positions before it under a new
  stamp. Taken as samples, the repeats make the motion a staircase whose steps the
  acceleration filter turns into inertial wrenches the robot never had (30 s of a UR5 at
  100 Hz / 79 Hz over 40 Hz: seven false events and a moment residual 21 times the
  sensor's noise). A repeat within the update period carries no new sample and is
  dropped. A robot holding still repeats its positions for far longer, and those messages
  stay; a coarse encoder repeats its value where its joints are slow while a driver
  repeats at any speed, so a time line is taken to republish only where the joints move
  several quanta a message around its repeats (:func:`republished`).
- **Stamped on arrival.** A driver that stamps each message when it receives it (or, when
  republishing, when it publishes it) writes the sample's time plus a delay: 0–12.7 ms
  for a republished update at 79 Hz, a network's fraction of a millisecond to a few for
  one stamped on arrival (an exponential delay of mean 0.5 ms at 79 Hz: a false event
  and five times the noise). The delay's jitter is turned into inertia again.
  :func:`regular_times` puts the samples back on the controller's clock: counted in
  periods, late by the least delay around them; :func:`smoother` keeps that timing only
  where it makes the motion markedly smoother (a recording with true stamps is rougher
  on any other clock: eight to twelve times, for the simulator's 50 µs sampling jitter).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from ftlog.io.stamps import repeats
from ftlog.timeline.accel import quantum
from ftlog.timeline.sliding import running_mean, running_min

#: a run of repeated messages shorter than this many update periods is republishing
HELD_PERIODS = 1.5
#: a time line republishes when such repeats are at least this share of its updates (a
#: 79 Hz driver over a 75 Hz controller: 5 %)
REPEAT_SHARE = 0.02
#: a repeat is the driver's where the joints move this many quanta a message around it
MOVING_QUANTA = 3.0
#: the span over which the updates' least lateness is taken (and then averaged), s
ENVELOPE_S = 2.0
#: consecutive updates this many periods apart or more skipped some (lost messages); one
#: period apart, they are less than two (each is late by less than a publishing period)
SKIP_PERIODS = 2.5


def update_period_ns(t: NDArray[np.int64], same: NDArray[np.bool_]) -> float:
    """The median interval (ns) between the messages that carry a new update."""
    tf = t[~same]
    return float(np.median(np.diff(tf))) if len(tf) > 2 else 0.0


def republished(
    t: NDArray[np.int64],
    q: NDArray[np.float64],
    period_ns: float | None = None,
    decided: bool | None = None,
    same: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """The messages to drop (M,): repeats of the message before within
    :data:`HELD_PERIODS` update periods of the update they repeat.

    Parameters
    ----------
    t : ndarray, shape (M,), int64
        The time line's stamps, increasing.
    q : ndarray, shape (M, J)
        Its joints' positions.
    period_ns : float, optional
        The controller's update period (default: measured, :func:`update_period_ns`).
    decided : bool, optional
        Whether the time line republishes (a long session's blocks take the session's
        answer); by default, when the short repeats no sampler could have made (see
        :func:`_sampled`) reach :data:`REPEAT_SHARE` of its updates.
    same : ndarray of bool, shape (M,), optional
        :func:`repeats` of ``q``, when the caller has it.
    """
    drop = np.zeros(len(t), bool)
    if decided is False:
        return drop
    same = repeats(q) if same is None else same
    if not same.any():
        return drop
    period = period_ns or update_period_ns(t, same)
    if period <= 0:
        return drop
    pad = np.zeros(1, np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate((pad, same.view(np.int8), pad))))
    starts, ends = edges[::2], edges[1::2]  # runs [start, end) of repeats of row start − 1
    short = (t[ends - 1] - t[starts - 1]) < HELD_PERIODS * period
    if decided is None and _sampled(q, starts, ends, short) < REPEAT_SHARE * int((~same).sum()):
        return drop
    drop[same] = np.repeat(short, ends - starts)  # the repeats, run by run, in order
    return drop


def _sampled(
    q: NDArray[np.float64],
    starts: NDArray[np.intp],
    ends: NDArray[np.intp],
    short: NDArray[np.bool_],
) -> int:
    """How many of the short runs' repeats no sampler could have made: the joints moved
    :data:`MOVING_QUANTA` encoder quanta a message or more across the run (a coarse
    encoder repeats its value only where its joint is slow)."""
    inside = short & (ends < len(q))
    a, b = starts[inside], ends[inside]
    if not a.size:
        return 0
    steps = np.array([quantum(q[:, j]) for j in range(q.shape[1])])
    moving = steps > 0  # joints that never change say nothing
    if not moving.any():
        return 0
    span = np.abs(q[b][:, moving] - q[a - 1][:, moving]) / steps[moving]
    fast = span.max(axis=1) >= MOVING_QUANTA * (b - a + 1)
    return int((b - a)[fast].sum())


def regular_times(
    t: NDArray[np.int64], fresh: NDArray[np.bool_], period_ns: float | None = None
) -> tuple[NDArray[np.int64], float, NDArray[np.bool_]]:
    """The stamps (M,) of a time line's messages ``t`` (M,) with each update (``fresh``,
    (M,): the first message of each) put back on the controller's clock, its update
    period (ns; ``period_ns`` when given, else fitted on the updates), and the messages
    to keep (M,).

    Each update is late by less than a period (a republished one by less than a publishing
    period): within a stretch of motion, consecutive updates are one period apart. A
    stretch ends where the robot held still (messages kept that repeat the one before) or
    the stamps are :data:`SKIP_PERIODS` apart (messages lost). In each, an update's
    lateness against its count from the stretch's first is its delay (plus the clocks'
    slow drift), whose lower envelope (the least lateness within :data:`ENVELOPE_S`,
    averaged over as long again) is taken off. The messages of a robot holding still keep
    their stamps, but for those its next update, moved earlier, now comes within half a
    period of (or before): published just before the update, they are left out (kept,
    they were stamps a nanosecond from the update's, whose second differences exploded:
    20 Hz over a 10 Hz controller left 1.3 N·m).
    """
    tf = t[fresh]
    keep = np.ones(len(t), bool)
    if len(tf) < 3:
        return t, float(period_ns or 0.0), keep
    gaps = np.diff(tf).astype(np.float64)
    held = np.diff(np.flatnonzero(fresh)) > 1
    guess = period_ns
    if guess is None:  # the mean of the one-period gaps (their delays cancel, a median's not)
        one = gaps[~held] if (~held).sum() > 2 else gaps
        guess = float(np.mean(one[one < SKIP_PERIODS * float(np.median(one))]))
    cut = np.flatnonzero(held | (gaps >= SKIP_PERIODS * guess)) + 1
    bounds = np.concatenate(([0], cut, [len(tf)]))
    first = np.repeat(bounds[:-1], np.diff(bounds))  # each update's stretch's first
    count = (np.arange(len(tf)) - first).astype(np.float64)
    rel = (tf - tf[first]).astype(np.float64)
    if period_ns is None and count.any():  # the period: every stretch's slope at once
        k = np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))  # each update's stretch
        n_k = np.bincount(k).astype(np.float64)
        dc = count - (np.bincount(k, count) / n_k)[k]
        dr = rel - (np.bincount(k, rel) / n_k)[k]
        guess = float(np.sum(dc * dr) / np.sum(dc * dc))
    late = rel - count * guess
    width = max(3, 2 * round(0.5 * ENVELOPE_S * 1e9 / guess) + 1)
    envelope = np.empty_like(late)
    for a, b in itertools.pairwise(bounds):  # a stretch at a time (tens an hour)
        envelope[a:b] = running_mean(running_min(late[a:b], width), width)
    ramp = np.arange(len(tf), dtype=np.int64)  # the updates strictly increasing
    out = t.copy()
    moved = tf[first] + np.rint(count * guess + envelope).astype(np.int64)
    out[fresh] = np.maximum.accumulate(moved - ramp) + ramp
    held_rows = np.flatnonzero(~fresh)  # messages that repeat an update
    if held_rows.size:
        at = np.flatnonzero(fresh)
        nxt = np.searchsorted(at, held_rows, side="right")  # each one's next update
        has = nxt < len(at)  # (the last ones have none)
        still = held_rows[has]
        keep[still] = (out[at[nxt[has]]] - out[still]) >= 0.5 * guess
    return out, guess, keep


#: another timing is kept where the motion's roughness on it is under this share of the
#: stamps' (true stamps: 8–12 times rougher on a regular clock; 0.5 ms arrival delays at
#: 79 Hz: 11 times smoother)
SMOOTHER = 0.5


#: :func:`roughness` reads at most this many stretches of this many messages, spread evenly
ROUGH_STRETCHES, ROUGH_ROWS = 16, 4096


def roughness(t: NDArray[np.int64], q: NDArray[np.float64]) -> float:
    """How rough the motion ``q`` (M, J) is on the time line ``t`` (M,): the RMS change of
    its second divided differences (its acceleration, rad/s², from one message to the next)
    summed over the joints, over at most :data:`ROUGH_STRETCHES` stretches spread evenly.
    A wrong timing moves every sample of a moving joint by its speed times the error, which
    the second differences amplify by the period squared."""
    n = len(t)
    if n < 4:
        return 0.0
    starts = np.unique(np.linspace(0, max(n - ROUGH_ROWS, 0), ROUGH_STRETCHES).astype(np.int64))
    total, count = np.zeros(q.shape[1]), 0
    for a in starts:
        tt, qq = t[a : a + ROUGH_ROWS], q[a : a + ROUGH_ROWS]
        if len(tt) < 4:
            continue
        h = np.diff(tt).astype(np.float64) * 1e-9
        slope = np.diff(qq, axis=0) / h[:, None]
        dd2 = 2.0 * np.diff(slope, axis=0) / (h[:-1] + h[1:])[:, None]
        total += np.square(np.diff(dd2, axis=0)).sum(axis=0)
        count += len(dd2) - 1
    return float(np.sqrt(total / max(count, 1)).sum())


def smoother(
    t: NDArray[np.int64],
    other: NDArray[np.int64],
    q: NDArray[np.float64],
    keep: NDArray[np.bool_] | None = None,
) -> bool:
    """Whether the motion ``q`` (M, J) is markedly smoother on ``other`` (M,; its ``keep``
    messages, default all) than on the stamps ``t`` (M,): its :func:`roughness` under
    :data:`SMOOTHER` of theirs."""
    if keep is not None and not keep.all():
        other, q_other = other[keep], q[keep]
    else:
        q_other = q
    return roughness(other, q_other) < SMOOTHER * roughness(t, q)
