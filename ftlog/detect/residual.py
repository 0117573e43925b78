"""The compensation's error: statistics of the external wrench where no contact was found."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
