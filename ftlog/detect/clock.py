"""The offset between the wrench's and the joint states' clocks, from free motion.

The wrench and the joint states often come from different machines (a sensor box, the
robot controller). If the joints' clock runs ``δ`` ahead, the prediction at wrench time t is
the robot's state at ``t − δ``: ``predicted(t) ≈ p(t) − δ ṗ(t)``, so the collision-free
residual carries ``δ ṗ(t)``. ``δ`` is the least-squares slope of the residual on the
prediction's time derivative over moving, collision-free frames (channels weighted by their
noise); its uncertainty is cluster-robust over blocks of ``BLOCK_S`` (the residual's model
error is correlated in time, white-noise formulas would flatter it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
