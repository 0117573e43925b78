"""The compensation's error: statistics of the external wrench where no contact was found."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.events import robust_sigma

__all__ = ["EXCESS_PAIRS", "ResidualStats", "model_excess", "offset_sigma", "residual_stats"]

F64 = NDArray[np.float64]


@dataclass
class ResidualStats:
    """The external wrench where no contact was detected (the compensation's error)."""

    n_frames: int
    force_rms_n: float  # RMS of |F_ext|
    moment_rms_nm: float  # RMS of |M_ext|
    force_axis_rms_n: F64  # (3,)
    moment_axis_rms_nm: F64  # (3,)


def residual_stats(ext: F64, free: NDArray[np.bool_]) -> ResidualStats:
    """RMS of |F| and |M| (and per axis) of ``ext`` (N, 6) over the ``free`` (N,) frames."""
    e = ext[free]  # the other frames may hold NaN
    if len(e) == 0:
        nan3 = np.full(3, np.nan)
        return ResidualStats(0, float("nan"), float("nan"), nan3, nan3)
    ms = np.einsum("ij,ij->j", e, e) / len(e)  # per-axis mean squares, one pass
    return ResidualStats(
        len(e),
        float(np.sqrt(ms[:3].sum())),
        float(np.sqrt(ms[3:].sum())),
        np.sqrt(ms[:3]),
        np.sqrt(ms[3:]),
    )


def offset_sigma(
    ext: F64,
    free: NDArray[np.bool_],
    t_ns: NDArray[np.int64],
    start: int,
    end: int,
    margin_s: float = 2.0,
) -> tuple[float, float] | None:
    """How far the compensation's error wanders on the time scale of one event: per axis,
    the RMS of the collision-free external wrench averaged over windows as long as the
    event ``[start, end)``, within ``margin_s`` seconds of it (frames ``t_ns`` (N,)).

    This is the constant wrench offset a contact's frames share (bias, model and filter
    error do not average out over the contact as noise does). Returns (force σ, N; moment σ,
    N·m), the mean of the axes' variances, or None when no window of free frames that long
    lies near the event.
    """
    n = end - start
    lo = int(np.searchsorted(t_ns, t_ns[start] - int(margin_s * 1e9)))
    hi = int(np.searchsorted(t_ns, t_ns[end - 1] + int(margin_s * 1e9), side="right"))
    ok = free[lo:hi]
    if n < 1 or int(ok.sum()) < n:
        return None
    x = np.where(ok[:, None], ext[lo:hi], 0.0)
    c = np.concatenate((np.zeros((1, 6)), np.cumsum(x, axis=0)))
    k = np.concatenate(([0], np.cumsum(ok)))
    full = (k[n:] - k[:-n]) == n  # windows of free frames only
    if not full.any():
        return None
    avg = (c[n:] - c[:-n])[full] / n
    ms = np.mean(avg * avg, axis=0)
    return float(np.sqrt(ms[:3].mean())), float(np.sqrt(ms[3:].mean()))


#: the noise floor's differences come from at most this many pairs of neighbouring free
#: frames, evenly spread over the session (its median's error: ~0.4 %)
EXCESS_PAIRS = 100_000


def model_excess(ext: F64, free: NDArray[np.bool_]) -> tuple[float, float, float, float]:
    """How far the collision-free residual is above the sensor's own noise: (force RMS,
    force floor, moment RMS, moment floor), each the mean over the three axes of ``ext``
    (N, 6). The floor is the white part, from the first differences between neighbouring
    free frames (``1.4826 · MAD / √2``, over at most :data:`EXCESS_PAIRS` of them, evenly
    spread): a model error is slow and cancels there, noise does not. NaN without free
    frames."""
    idx = np.flatnonzero(free)
    if idx.size < 10:
        return (float("nan"),) * 4
    pair = idx[:-1][np.diff(idx) == 1]
    pair = pair[:: max(1, -(-pair.size // EXCESS_PAIRS))]
    d = ext[pair + 1] - ext[pair]
    floor = robust_sigma(d, max(len(d), 1)) / np.sqrt(2.0)
    rms = residual_stats(ext, free)
    return (
        rms.force_rms_n / np.sqrt(3.0),
        float(np.sqrt(np.mean(floor[:3] ** 2))),
        rms.moment_rms_nm / np.sqrt(3.0),
        float(np.sqrt(np.mean(floor[3:] ** 2))),
    )
