"""Whether a recording's joint velocities are its positions' derivative.

Not every driver that fills ``JointState.velocity`` fills it with the joints' velocities:
``joint_state_publisher`` aggregating sources writes 0 for the joints whose source has none,
position-only hardware interfaces report 0, a custom driver may write degrees per second.
Trusted, such velocities put wrong centrifugal and Coriolis terms into the prediction
wherever the robot moves. The test here integrates the messages' velocities over windows of
:data:`WINDOW_S` and compares them with the positions' change over the same windows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: the windows over which velocities are integrated, s: long against a driver's sample-and-hold
#: and a filter's lag (a 20 ms lag on a 0.5 Hz motion misfits by 6 %), short against a motion
WINDOW_S = 0.5
#: the largest RMS misfit of the integrated velocities, as a share of the positions' RMS
#: change, that velocities may show (zeros misfit by 100 %, degrees by 5600 %)
MISFIT = 0.3
#: a joint whose positions change by less than this over the windows (RMS, rad or m) tells
#: nothing (a still joint's zero velocity is right)
MOVES = 1e-3
#: windows compared at most, evenly spread over the time line
MAX_WINDOWS = 256


def velocity_misfit(t_ns: NDArray[np.int64], q: F64, dq: F64) -> float:
    """The worst joint's RMS misfit between its integrated velocities and its positions'
    change over windows of :data:`WINDOW_S`, as a share of that change (0: they agree);
    NaN when no joint moves by :data:`MOVES` or the time line is shorter than two windows.

    Parameters
    ----------
    t_ns : ndarray, shape (M,)
        Stamps, increasing.
    q, dq : ndarray, shape (M, J)
        Positions and the messages' velocities (finite).
    """
    if len(t_ns) < 3:
        return float("nan")
    s = (t_ns - t_ns[0]) * 1e-9
    edges = np.unique(np.searchsorted(s, np.arange(0.0, s[-1], WINDOW_S)))
    if len(edges) < 3:
        return float("nan")
    # at most MAX_WINDOWS windows, evenly spread (the misfit is an RMS: no more are needed)
    pick = np.unique(np.linspace(0, len(edges) - 2, min(MAX_WINDOWS, len(edges) - 1)).astype(int))
    moved = np.empty((len(pick), q.shape[1]))
    integrated = np.empty_like(moved)
    for r, w in enumerate(pick):
        a, b = int(edges[w]), int(edges[w + 1])
        moved[r] = q[b] - q[a]
        v, dt = dq[a : b + 1], np.diff(s[a : b + 1])
        integrated[r] = 0.5 * (dt @ (v[1:] + v[:-1]))
    change = np.sqrt(np.mean(moved**2, axis=0))
    miss = np.sqrt(np.mean((integrated - moved) ** 2, axis=0))
    moving = change >= MOVES
    if not moving.any():
        return float("nan")
    return float(np.max(miss[moving] / change[moving]))


def velocities_follow(t_ns: NDArray[np.int64], q: F64, dq: F64) -> tuple[bool, float]:
    """(whether the messages' velocities can be used, their misfit): False when the misfit
    (:func:`velocity_misfit`) exceeds :data:`MISFIT`."""
    m = velocity_misfit(t_ns, q, dq)
    return not (m > MISFIT), m
