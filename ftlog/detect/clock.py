"""The offset between the wrench's and the joint states' clocks, from free motion.

The wrench and the joint states often come from different machines (a sensor box, the
robot controller). If the joints' clock runs ``δ`` ahead, the prediction at wrench time t is
the robot's state at ``t − δ``: ``predicted(t) ≈ p(t) − δ ṗ(t)``, so the collision-free
residual carries ``δ ṗ(t)``. ``δ`` is the least-squares slope of the residual on the
prediction's time derivative over moving, collision-free frames (channels weighted by their
noise); its uncertainty is cluster-robust over blocks of ``BLOCK_S`` (the residual's model
error is correlated in time, white-noise formulas would flatter it).

That slope holds for offsets small against the motion's own time scale; clocks that
disagree by a large part of a second or by seconds (two machines without a common time)
are first found by :func:`coarse_offset`: the prediction shifted by whole frames against
the readings, the shift whose residual is least.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.convention import usable as usable_rows
from ftlog.detect.events import robust_sigma

__all__ = [
    "BLOCK_S",
    "COARSE_GAIN",
    "COARSE_GATE",
    "COARSE_MAX_S",
    "COARSE_ROWS",
    "COARSE_STEP_S",
    "MAX_FRAMES",
    "MIN_S",
    "SIGNIFICANT_Z",
    "ClockOffset",
    "coarse_offset",
    "estimate_offset",
    "significant",
]

F64 = NDArray[np.float64]

MAX_FRAMES = 100_000
BLOCK_S = 0.5
#: corrected when this many standard deviations from zero and at least MIN_S
SIGNIFICANT_Z = 4.0
MIN_S = 2e-4


@dataclass(frozen=True)
class ClockOffset:
    """The joints' clock against the wrench's.

    Attributes
    ----------
    offset_s, sigma_s : float
        How far the joint states' stamps run ahead of the wrench's, and its standard deviation.
    corrected : bool
        The joint stamps were moved by ``−offset_s`` before the analysis.
    source : str
        ``estimated`` (from the data), ``given`` (``--time-offset``) or ``none``.
    """

    offset_s: float
    sigma_s: float
    corrected: bool
    source: str

    def describe(self) -> str:
        if self.source == "given":
            return f"clock offset {self.offset_s * 1e3:.3f} ms given (--time-offset); corrected"
        if self.source == "none":
            return "clock offset: not estimated (too little free motion)"
        verdict = "corrected" if self.corrected else "not significant, not corrected"
        return (
            f"clock offset (joints ahead of the wrench) {self.offset_s * 1e3:.3f} ± "
            f"{self.sigma_s * 1e3:.3f} ms, from the free motion; {verdict}"
        )


def _slope(d: F64, r: F64, w: F64) -> float:
    den = float(np.sum(d * d * w))
    return float(np.sum(d * r * w)) / den if den > 0 else 0.0


def estimate_offset(
    t_ns: NDArray[np.int64],
    predicted: F64,
    residual: F64,
    use: NDArray[np.bool_],
    sigma: tuple[float, float],
) -> tuple[float, float] | None:
    """``(δ, σ_δ)`` in seconds from ``predicted`` and the tared ``residual`` (N, 6) over the
    ``use`` frames (N,) (collision-free, valid); None when there is too little motion."""
    idx = np.flatnonzero(use[1:-1]) + 1
    idx = idx[use[idx - 1] & use[idx + 1]]
    if idx.size < 500:
        return None
    idx = idx[:: max(1, -(-idx.size // MAX_FRAMES))]
    dt = (t_ns[idx + 1] - t_ns[idx - 1]) * 1e-9
    dp = (predicted[idx + 1] - predicted[idx - 1]) / dt[:, None]
    r = residual[idx]
    sf, sm = max(sigma[0], 1e-6), max(sigma[1], 1e-7)  # an ideal sensor: equal weights
    w = np.array([1 / sf**2] * 3 + [1 / sm**2] * 3)[None]
    # the slope of the residual on ṗ, with each channel's mean taken out (the bias' error)
    dp_c = dp - dp.mean(axis=0)
    r_c = r - r.mean(axis=0)
    if float(np.sum(dp_c**2 * w)) <= 0:
        return None
    delta = _slope(dp_c, r_c, w)
    # cluster-robust (sandwich) variance over blocks of BLOCK_S: the residual's model error
    # is correlated within a block, independent between blocks; a block without motion adds
    # nothing (its ṗ is zero)
    score = np.sum(dp_c * (r_c - delta * dp_c) * w, axis=1)
    block = ((t_ns[idx] - t_ns[idx[0]]) // int(BLOCK_S * 1e9)).astype(np.int64)
    sums = np.bincount(block, weights=score)
    den = float(np.sum(dp_c * dp_c * w))
    sd = float(np.sqrt(np.sum(sums**2)) / den)
    return delta, sd


def significant(delta: float, sd: float) -> bool:
    """Worth correcting: clear of its uncertainty and of the stamps' own precision."""
    return abs(delta) > max(SIGNIFICANT_Z * sd, MIN_S)


#: how far :func:`coarse_offset` looks either way, s, and in what steps (the first-order
#: estimate takes it from there: it holds to tens of milliseconds)
COARSE_MAX_S, COARSE_STEP_S = 5.0, 0.02
#: rows it compares at each shift
COARSE_ROWS = 1000
#: a shift is taken when its residual is under this share of the unshifted one's
COARSE_GAIN = 0.5
#: ... and only searched for when the unshifted residual is this many times the noise's,
#: and taken only when within it (the median over rows of the six noise-weighted channels'
#: sum of squares: about 5.3 for noise alone)
COARSE_GATE = 4.0 * 5.35


def _scores(meas: F64, predicted: F64, rows: NDArray[np.intp], shifts: NDArray[np.intp],
            w: F64) -> F64:  # fmt: skip
    """The median over ``rows`` of the weighted residual's sum of squares, each channel
    less its median, for each shift of the prediction."""
    out = np.empty(shifts.size)
    for a in range(0, shifts.size, 64):  # (64, rows, 6) at a time
        s = shifts[a : a + 64]
        r = meas[None] - predicted[rows[None, :] + s[:, None]] * w
        r -= np.median(r, axis=1, keepdims=True)
        out[a : a + 64] = np.median(np.sum(r * r, axis=2), axis=1)
    return out


def coarse_offset(
    t_ns: NDArray[np.int64], measured: F64, predicted: F64, valid: NDArray[np.bool_]
) -> float | None:
    """How far (s) the joints' clock runs ahead of the wrench's, to a step
    (:data:`COARSE_STEP_S`, up to :data:`COARSE_MAX_S` either way), when that is far enough
    to matter: the readings (N, 6) against the prediction (N, 6) shifted by whole frames,
    compared over :data:`COARSE_ROWS` rows at each shift by the median over rows of the
    residual weighted by each channel's noise (from its successive differences), each
    channel less its median (the bias; the median: the contacts). Searched only when the
    unshifted residual is beyond :data:`COARSE_GATE`; None unless a shift leaves under
    :data:`COARSE_GAIN` of it (a robot that barely moves says nothing) and within the gate
    (the model then fits: a wrong one, a sensor taken for another link's, is shifted by no
    offset into fitting; 1.6e6 against 2.3–5.0 for true offsets of 0.7–2 s)."""
    n = len(t_ns)
    if n < 100:
        return None
    period = float(np.median(np.diff(t_ns[: min(n, 100_000)]))) * 1e-9
    if not period > 0:
        return None
    reach = min(int(COARSE_MAX_S / period), n // 4)
    step = max(1, round(COARSE_STEP_S / period))
    shifts = step * np.arange(-(reach // step), reach // step + 1)  # 0 among them
    if shifts.size < 3:
        return None
    lo, hi = -int(shifts[0]), n - int(shifts[-1])
    usable = usable_rows(measured, predicted, valid)
    # rows spread over the session whose every shifted prediction is usable too (a gap's
    # rows are left out): the unusable frames before either end of the span, counted
    bad = np.zeros(n + 1, np.int32)
    np.cumsum(~usable, out=bad[1:])
    rows = np.linspace(lo, hi - 1, min(4 * COARSE_ROWS, hi - lo)).astype(np.int64)
    rows = rows[bad[rows + int(shifts[-1]) + 1] == bad[rows + int(shifts[0])]]
    if rows.size < 200:
        return None
    rows = rows[np.linspace(0, rows.size - 1, min(COARSE_ROWS, rows.size)).astype(np.int64)]
    d = np.diff(measured[rows[: min(rows.size, 20_000)]], axis=0)
    noise = robust_sigma(d, max(len(d), 1)) / np.sqrt(2.0)
    w = 1.0 / np.maximum(noise, 1e-9)
    meas = measured[rows] * w
    zero = float(_scores(meas, predicted, rows, np.zeros(1, np.intp), w)[0])
    if zero <= COARSE_GATE:
        return None
    score = _scores(meas, predicted, rows, shifts, w)
    best = int(np.argmin(score))
    if score[best] >= COARSE_GAIN * zero or score[best] > COARSE_GATE:
        return None  # no better, or no shift that makes the model fit (a wrong model)
    return float(shifts[best]) * period
