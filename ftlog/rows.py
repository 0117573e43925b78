"""Row-wise tests of (N, C) arrays, without a reduction over the short axis.

numpy's reductions along a short last axis (``np.isfinite(x).all(axis=1)`` on a (N, 6)
wrench) run an inner loop of C elements per row: on 600 000 rows they take twice as long as
C passes over the columns (12.7 against 6.1 ms), and the finiteness of the rows' sums a
third of that again.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["finite_rows", "row_dots", "row_norms", "rows_within"]


def finite_rows(x: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Rows of ``x`` (N, C) whose every value is finite: (N,) bool (all, for C = 0).

    The rows' sums first (one matrix-vector product: a third of the column passes' time),
    where NaN and ±inf propagate; only the rows whose sum is not finite (those, and finite
    values whose sum overflows) are tested a value at a time."""
    if x.shape[0] == 0 or x.shape[1] == 0:
        return np.ones(x.shape[0], bool)
    with np.errstate(over="ignore", invalid="ignore"):
        out: NDArray[np.bool_] = np.isfinite(x @ np.ones(x.shape[1]))
    bad = np.flatnonzero(~out)
    if bad.size:
        out[bad] = np.isfinite(x[bad]).all(axis=1)
    return out


def rows_within(x: NDArray[np.float64], limit: float) -> NDArray[np.bool_]:
    """Rows of ``x`` (N, C) whose every value is within ``limit`` of zero (``|x| < limit``;
    NaN is not): (N,) bool (all, for C = 0)."""
    out: NDArray[np.bool_] = np.ones(x.shape[0], bool)
    with np.errstate(invalid="ignore"):
        for c in range(x.shape[1]):
            out &= np.abs(x[:, c]) < limit
    return out


def row_dots(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Dot products ``x · y`` of 3-vectors over the last axis, in three products instead of a
    reduction over the short axis.

    Parameters
    ----------
    x, y : ndarray, shape (..., 3)
        Vectors in one frame; their leading shapes broadcast.

    Returns
    -------
    ndarray, shape (...,)
        ``x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]``.
    """
    out: NDArray[np.float64] = x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]
    return out


def row_norms(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lengths of the vectors ``x`` (..., 3): (...,), summed as ``np.linalg.norm(x,
    axis=-1)`` sums them (to the bit), in three products instead of its reduction over the
    short axis (3.8 against 7.4 ms on 200 000 gathered rows; 20 against 94 µs on (7, 600, 3))."""
    out: NDArray[np.float64] = np.sqrt(row_dots(x, x))
    return out
