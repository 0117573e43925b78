"""Messages of a second publisher of the same joints, told from the robot's own.

A launch file that starts ``joint_state_publisher`` beside the robot's driver puts its
default positions (zeros, or a GUI's sliders) onto ``/joint_states`` a few times a second,
between the driver's messages and under the same names. Taken as samples, each is a jump
to another pose and back within two messages: accelerations of thousands of rad/s², an
inertial wrench the robot never had (a UR5 at 500 Hz with such a publisher at 10 Hz: none
of 9 contacts localized, a moment residual of 19.7 N·m). No motion leaves its neighbours
and comes back between two messages; a measurement glitch of the encoder does the same,
and is dropped alike. A publisher of one fixed pose as fast as the driver (every other
message) leaves no neighbour to compare with; its messages are told by their pose, the same
in every one of them and never next to each other (:func:`fixed_pose`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: a message is far from its neighbours beyond this many of the stream's median steps
STEPS = 3.0
#: and beyond this, rad (or m): a coarse encoder's steps are mostly zero
FLOOR = 0.01
#: and beyond this many times the distance between its two neighbours
AGAINST_SKIP = 3.0


def steps(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each message's largest step to the next (M-1,) over the joints of ``q`` (M, J)."""
    return _row_max(np.abs(np.diff(q, axis=0)))


def intruders(q: NDArray[np.float64], step: NDArray[np.float64] | None = None) -> NDArray[np.bool_]:
    """Messages (M,) whose positions ``q`` (M, J) leave both neighbours by more than the
    gate (:data:`STEPS` median steps, at least :data:`FLOOR`, and :data:`AGAINST_SKIP`
    times the neighbours' own distance) on some joint: an intruding publisher's, or a
    glitch. The first and last messages are tested against the two next to them.
    ``step``: :func:`steps` of ``q``, when the caller has it."""
    m = len(q)
    out = np.zeros(m, bool)
    if m < 3:
        return out
    step = steps(q) if step is None else step  # (M-1,): message k to k+1
    gate = max(STEPS * float(np.median(step[:: max(1, len(step) // 100_000)])), FLOOR)
    # only a message with a step beyond the gate on either side can leave its neighbours
    cand = np.flatnonzero(step > gate)
    cand = np.unique(np.concatenate((cand, cand + 1)))
    if not cand.size:
        return out
    inner = cand[(cand > 0) & (cand < m - 1)]
    skip = _row_max(np.abs(q[inner + 1] - q[inner - 1]))
    leave = np.minimum(step[inner - 1], step[inner])
    out[inner] = leave > np.maximum(gate, AGAINST_SKIP * skip)
    # the first and the last against the two after (before) them: a block of a long session
    # starts and ends anywhere
    for k, a, b in ((0, 1, 2), (m - 1, m - 2, m - 3)):
        away = min(float(np.abs(q[k] - q[a]).max()), float(np.abs(q[k] - q[b]).max()))
        out[k] = away > max(gate, AGAINST_SKIP * float(np.abs(q[a] - q[b]).max()))
    return out


def _row_max(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each row's maximum of ``x`` (n, J), a column at a time (a reduction over a short
    axis is several times slower)."""
    out = x[:, 0].copy()
    for c in range(1, x.shape[1]):
        np.maximum(out, x[:, c], out=out)
    return out


#: a pose is a second publisher's when at least this share of the messages carry it
POSE_SHARE = 0.05
#: and at least this share of those have no neighbour with the same pose (a robot holding
#: still repeats its pose in runs)
SCATTERED = 0.5


_PRIMES = np.array([2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53], np.float64)


def fixed_pose(
    q: NDArray[np.float64], step: NDArray[np.float64] | None = None
) -> NDArray[np.bool_]:
    """Messages (M,) that carry one and the same pose ``q`` (M, J) scattered among the others:
    a second publisher of a fixed pose (``joint_state_publisher``'s defaults) at any rate.
    Only looked for where the stream jumps (a step beyond :data:`FLOOR` in a tenth of its
    messages or more). ``step``: :func:`steps` of ``q``, when the caller has it."""
    m = len(q)
    out = np.zeros(m, bool)
    if m < 20:
        return out
    step = steps(q) if step is None else step
    if np.count_nonzero(step > FLOOR) < 0.1 * m:
        return out
    # a pose's fingerprint (equal poses: equal); irrational weights, so that whole numbers
    # of an encoder's quanta on several joints do not sum to another pose's (1, 1.2, 1.4 …
    # did: a UR5 ending a move took its rest pose's fingerprint, and was dropped)
    key = q @ np.sqrt(
        _PRIMES[: q.shape[1]] if q.shape[1] <= len(_PRIMES) else np.arange(2, q.shape[1] + 2)
    )
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    top = int(np.argmax(counts))
    if counts[top] < POSE_SHARE * m:
        return out
    same: NDArray[np.bool_] = inverse == top
    rows, freq = np.unique(q[same], axis=0, return_counts=True)
    same &= (q == rows[int(np.argmax(freq))]).all(axis=1)  # the pose itself, not its key
    alone = same.copy()
    alone[1:] &= ~same[:-1]
    alone[:-1] &= ~same[1:]
    if alone.sum() < SCATTERED * same.sum():
        return out
    return same
