"""Stamps as a reader finds them: runs of equal stamps from a clock coarser than the
messages spread evenly (:func:`spread_equal_stamps`), and messages that repeat the one
before (:func:`repeats`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["COARSE_SHARE", "repeats", "spread_equal_stamps"]

#: a clock is coarser than the messages when at least this share of the stamps repeat
COARSE_SHARE = 0.1


def spread_equal_stamps(t: NDArray[np.int64]) -> tuple[NDArray[np.int64], float]:
    """Stamps ``t`` (M,) that repeat in runs (a clock coarser than the messages: a 10 ms
    tick at 500 Hz stamps five messages alike) spread evenly from each run's stamp up to
    the next run's (the last run by the time line's mean period). Returns the stamps
    (``t`` itself when none repeat) and the clock's median tick, ns (0.0: fewer than
    :data:`COARSE_SHARE` of the stamps repeat, as a stamp that went backwards onto another
    does, which is spread alike)."""
    new = np.ones(len(t), bool)
    new[1:] = t[1:] != t[:-1]
    if new.all():
        return t, 0.0
    start = np.flatnonzero(new)
    length = np.diff(np.append(start, len(t)))
    run = np.cumsum(new) - 1
    mean_ns = (float(t[-1]) - float(t[0])) / max(len(t) - 1, 1)
    nxt = np.append(t[start[1:]].astype(np.float64), float(t[-1]) + length[-1] * mean_ns)
    t0 = t[start].astype(np.float64)
    pos = np.arange(len(t)) - start[run]
    out = np.round(t0[run] + pos / length[run] * (nxt - t0)[run]).astype(np.int64)
    if (~new).sum() < COARSE_SHARE * len(t):  # a few stamps again: no coarse clock
        return out, 0.0
    tick = float(np.median(np.diff(t[start]))) if len(start) > 1 else mean_ns
    return out, tick


def repeats(q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Messages (M,) whose positions ``q`` (M, J) all equal the message before's."""
    same = np.zeros(len(q), bool)
    if len(q) > 1:  # a column at a time (a reduction over the short axis is slower)
        same[1:] = True
        for c in range(q.shape[1]):
            same[1:] &= q[1:, c] == q[:-1, c]
    return same
