"""Sliding-window minimum and mean of a series, its ends held, in numpy alone.

The same values, to the bit, as ``scipy.ndimage.minimum_filter1d`` and ``uniform_filter1d``
with ``mode="nearest"`` (a test holds them to scipy's), without ``scipy.ndimage``'s 0.18 s
of import in every process that reads a recording.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def _held(x: F64, width: int) -> F64:
    """``x`` (n,) with ``width // 2`` copies of its first value before it and
    ``width - width // 2 - 1`` of its last after it: (n + width − 1,)."""
    before, after = width // 2, width - width // 2 - 1
    return np.concatenate((np.full(before, x[0]), x, np.full(after, x[-1])))


def running_min(x: F64, width: int) -> F64:
    """The least of the ``width`` samples about each sample of ``x`` (n,), finite: (n,).

    Blocks of ``width`` samples, each one's running minimum from its start and from its end
    (van Herk, Gil and Werman): every window spans the end of one block and the start of
    the next, so two running minima and one comparison a sample, whatever the width."""
    x = np.asarray(x, dtype=np.float64)
    if width < 1:
        raise ValueError(f"running_min: width {width}")
    n = len(x)
    if n == 0 or width == 1:
        return x.copy()
    padded = _held(x, width)
    blocks = -(-len(padded) // width)
    buf = np.full(blocks * width, np.inf)
    buf[: len(padded)] = padded
    grid = buf.reshape(blocks, width)
    from_start = np.minimum.accumulate(grid, axis=1).ravel()
    from_end = np.minimum.accumulate(grid[:, ::-1], axis=1)[:, ::-1].ravel()
    out: F64 = np.minimum(from_end[:n], from_start[width - 1 : width - 1 + n])
    return out


def running_mean(x: F64, width: int) -> F64:
    """The mean of the ``width`` samples about each sample of ``x`` (n,): (n,).

    As scipy sums them: the first window's sum, then, sample by sample, the one entering
    less the one leaving added to it (one accumulation, in order), each sum over ``width``.
    """
    x = np.asarray(x, dtype=np.float64)
    if width < 1:
        raise ValueError(f"running_mean: width {width}")
    n = len(x)
    if n == 0:
        return x.copy()
    padded = _held(x, width)
    first = np.add.accumulate(np.concatenate(([0.0], padded[:width])))[-1]
    steps = padded[width : width + n - 1] - padded[: n - 1]
    sums = np.add.accumulate(np.concatenate(([first], steps)))
    out: F64 = sums / width
    return out
