"""Savitzky–Golay filtering in numpy alone (``scipy.signal`` costs 0.6 s of import per process).

Equal to ``scipy.signal.savgol_filter(x, window, order, deriv, delta, mode="interp", axis=0)``
(a test holds them to 1e-9): a least-squares polynomial of ``order`` through each centred
window of ``window`` samples, its ``deriv``-th derivative at the centre; the first and last
``window // 2`` samples take the derivative of the polynomial through the first or last
window at their own position.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from ftlog.parallel import run_blocks, threads

F64 = NDArray[np.float64]
_BLOCK = 16384
_FFT_FROM = 48  # taps from which overlap-save FFT filtering beats one axpy per tap
#: overlap-save blocks :func:`savgol_many` transforms in one call: fewer calls than one per
#: block, the arrays of a call still in the cache (all blocks at once was slower than one at
#: a time). Six columns of 300 000 samples, five windows: 151 → 71 ms on one thread, 57 → 43
#: ms on two. Each block's transform is the one it had alone, to the bit.
FFT_GROUP = 8


def _correlate_fft(x: F64, c: F64, out: F64) -> None:
    """``out[i] = Σ_k c[k] x[i + k]`` for ``x`` (n, …) and taps ``c`` (w,): overlap-save with
    FFT blocks of a power of two ≥ 8 w, into ``out`` (n − w + 1, …)."""
    w = len(c)
    m = x.shape[0] - w + 1
    size = 1 << max(12, int(np.ceil(np.log2(8 * w))))
    step = size - w + 1
    spec = np.fft.rfft(c[::-1], size)
    spec = spec.reshape((-1,) + (1,) * (x.ndim - 1))
    starts = list(range(0, m, step))
    per = max(1, -(-len(starts) // threads()))

    def part(k: int) -> None:  # a contiguous run of blocks a thread (inline on one)
        for s in starts[k : k + per]:
            e = min(m, s + step)
            seg = x[s : e + w - 1]
            y = np.fft.irfft(np.fft.rfft(seg, size, axis=0) * spec, size, axis=0)
            out[s:e] = y[w - 1 : w - 1 + (e - s)]

    run_blocks(part, range(0, len(starts), per))


def correlate_valid(x: F64, c: F64, out: F64 | None = None) -> F64:
    """``out[i] = Σ_k c[k] x[i + k]`` for ``x`` (n, …) and taps ``c`` (w,): (n − w + 1, …),
    every column at once, into ``out`` when given. One axpy per tap a cache-sized block of
    rows at a time (blocks on threads) for short filters, else overlap-save FFT blocks."""
    w = len(c)
    m = x.shape[0] - w + 1
    if out is None:
        out = np.empty((max(m, 0), *x.shape[1:]))
    if m <= 0:
        return out
    if w > _FFT_FROM:
        _correlate_fft(x, c, out)
        return out
    res = out

    def rows(s: int) -> None:
        e = min(m, s + _BLOCK)
        acc = res[s:e]
        np.multiply(x[s:e], c[0], out=acc)
        for k in range(1, w):
            acc += c[k] * x[s + k : e + k]

    run_blocks(rows, range(0, m, _BLOCK))
    return out


def _eval_rows(window: int, order: int, deriv: int, delta: float, at: F64) -> F64:
    """Filter rows (len(at), window): the ``deriv``-th derivative, at offsets ``at`` (samples
    from the window's centre), of the least-squares polynomial through a window."""
    half = window // 2
    scale = float(max(half, 1))
    u = (np.arange(window) - half) / scale  # scaled for conditioning
    pinv = np.linalg.pinv(np.vander(u, order + 1, increasing=True))  # (order+1, window)
    out = np.zeros((len(at), window))
    for m in range(deriv, order + 1):
        fac = math.factorial(m) / math.factorial(m - deriv)
        out += np.outer(fac * (np.asarray(at) / scale) ** (m - deriv), pinv[m])
    return out / (scale * delta) ** deriv


@lru_cache(maxsize=256)
def edge_rows(window: int, order: int, deriv: int, delta: float, tail: bool) -> F64:
    """The rows :func:`savgol_filter` applies to the first (``tail`` False) or last window
    for the first or last ``window // 2`` outputs; cached, read-only."""
    h = window // 2
    at = np.arange(1, h + 1, dtype=np.float64) if tail else np.arange(-h, 0, dtype=np.float64)
    out = _eval_rows(window, order, deriv, delta, at)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=1024)
def savgol_coeffs(window: int, order: int, deriv: int = 0, delta: float = 1.0) -> F64:
    """The centred filter's weights (window,), in sample order (not reversed for
    convolution); read-only (the same taps are asked for again and again)."""
    out: F64 = _eval_rows(window, order, deriv, delta, np.zeros(1))[0]
    out.setflags(write=False)
    return out


def savgol_filter(x: F64, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> F64:
    """Filter ``x`` (N, …) along axis 0; ``window`` odd, ``order < window`` and ``N >= window``.

    Returns
    -------
    ndarray, shape of ``x``
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if window % 2 != 1 or order >= window or n < window:
        raise ValueError(f"savgol: window {window}, order {order}, {n} samples")
    half = window // 2
    c = savgol_coeffs(window, order, deriv, delta)
    out = np.empty_like(x)
    correlate_valid(x, c, out[half : n - half])  # the centred outputs
    edge = edge_rows(window, order, deriv, delta, False)
    out[:half] = np.tensordot(edge, x[:window], axes=(1, 0))
    tail = edge_rows(window, order, deriv, delta, True)
    out[n - half :] = np.tensordot(tail, x[n - window :], axes=(1, 0))
    return out


def savgol_many(
    x: F64, windows: list[int], order: int, deriv: int = 0, delta: float = 1.0
) -> list[F64]:
    """:func:`savgol_filter` of a signal ``x`` (n,) with several odd ``windows`` (each
    ``<= n``) at once: the centred outputs by overlap-save with each block's FFT shared by
    every window, the edges as :func:`savgol_filter` computes them. Returns one (n,) array
    per window, equal to ``savgol_filter(x, w, order, deriv, delta)``."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    if not windows:
        return []
    big = max(windows)
    if any(w % 2 != 1 or order >= w for w in windows) or n < big:
        raise ValueError(f"savgol: windows {windows}, order {order}, {n} samples")
    H = big // 2
    size = 1 << max(12, int(np.ceil(np.log2(8 * big))))
    step = size - 2 * H
    taps = [savgol_coeffs(w, order, deriv, delta) for w in windows]
    specs = []
    for c in taps:
        h = len(c) // 2
        g = np.zeros(size)
        g[: h + 1] = c[h::-1]  # g[t] = c[h - t], t = 0…h
        if h:
            g[-h:] = c[2 * h : h : -1]  # g[size - u] = g[-u] = c[h + u], u = h…1
        specs.append(np.fft.rfft(g))
    spec_w = np.stack(specs)[:, None, :]  # (W, 1, size // 2 + 1)
    both = np.empty((len(windows), n))
    outs = list(both)
    m = max(n - 2 * H, 0)
    full = m // step  # the blocks whose every sample is in x, FFT_GROUP at a time
    blocks = sliding_window_view(x, size)[::step] if full else x[:0, None]
    for b0 in range(0, full, FFT_GROUP):
        b1 = min(full, b0 + FFT_GROUP)
        y = np.fft.irfft(np.fft.rfft(blocks[b0:b1], axis=1)[None] * spec_w, size, axis=2)
        both[:, H + b0 * step : H + b1 * step] = y[:, :, H : H + step].reshape(len(windows), -1)
    for s in range(full * step, m, step):  # the last block, shorter (zero-padded)
        e = min(m, s + step)  # centres s + H … e + H
        y = np.fft.irfft(np.fft.rfft(x[s : e + 2 * H], size)[None] * spec_w[:, 0], size, axis=1)
        both[:, s + H : e + H] = y[:, H : H + e - s]
    for w, c, out in zip(windows, taps, outs, strict=True):
        h = w // 2
        if h < H:  # centred outputs the shared blocks do not reach, directly
            for a, b in ((h, H), (n - H, n - h)):
                if b > a:
                    out[a:b] = sliding_window_view(x[a - h : b + h], w) @ c
        out[:h] = edge_rows(w, order, deriv, delta, False) @ x[:w]
        out[n - h :] = edge_rows(w, order, deriv, delta, True) @ x[n - w :]
    return outs
