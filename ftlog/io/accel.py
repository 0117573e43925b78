"""Choosing each joint's acceleration filter from the recording itself.

A centred Savitzky–Golay filter of order ``p`` over ``w`` samples trades noise (white
position noise σ through the filter: σ ‖c‖) against bias (the part of the motion the
polynomial cannot follow: ``|H(f) − (i2πf)²|`` at the motion's own frequencies). Both are
read off the data: the position spectrum ``S_q(f)`` comes from a Welch estimate of the
second difference (which whitens the motion's low-frequency dominance, so the window's
leakage stays far below the noise), σ² from its high-frequency plateau, and the motion's
spectrum is what stands above that plateau. For every candidate order and window (in
seconds, from the shortest valid one to ``max_window_s``) the predicted mean square error

    E(p, w) = 2 Σ_{f>0} (H(f) + (2πf)²)² S_m(f) Δf + σ² Σ c_k²

is evaluated through the FFT of the filter's taps, and the smallest wins. Nothing here
assumes a rate: windows are chosen in samples of the joint's own period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.io.savgol import savgol_coeffs

F64 = NDArray[np.float64]

ORDERS = (3, 5, 7)
MAX_WINDOW_S = 0.6
MIN_WINDOW_S = 0.0  # no floor in seconds: the order sets the shortest window


@dataclass(frozen=True)
class JointFilter:
    """One joint's acceleration filter and its figures of merit.

    Attributes
    ----------
    order, window : int
        Savitzky–Golay polynomial order and window (samples, odd).
    period_s : float
        The joint's sample period, s.
    noise : float
        Estimated white position noise σ (rad, or m for a prismatic joint).
    accel_noise : float
        σ through the filter: the acceleration's noise std, rad/s².
    accel_error : float
        Predicted RMS acceleration error, noise and bias together, rad/s² (NaN when the
        window was given rather than chosen and no spectrum could be estimated).
    """

    order: int
    window: int
    period_s: float
    noise: float
    accel_noise: float
    accel_error: float

    @property
    def window_s(self) -> float:
        return self.window * self.period_s


def min_window(order: int) -> int:
    """The shortest odd window a Savitzky–Golay filter of ``order`` accepts."""
    w = order + 1
    return w if w % 2 else w + 1


def odd_window(window_s: float, period_s: float, order: int) -> int:
    """``window_s`` in samples of ``period_s``: odd, and at least :func:`min_window`."""
    n = round(window_s / period_s)
    n += 1 - n % 2
    return max(n, min_window(order))


def _spectrum(
    x: F64, dt: float, seg_s: float = 4.0, max_segments: int = 256
) -> tuple[F64, F64, int] | None:
    """Welch estimate of the two-sided position spectrum ``S_q`` (rad²/Hz) at the positive
    frequencies ``f`` of a segment length ``L``: (f, S_q, L); None when too short.

    Segments of about ``seg_s`` seconds (a power of two, at least 256 samples) overlap by
    half, so every instant is seen near a segment's centre (a transient near a segment's
    edge would be tapered away); at most ``max_segments`` of them, evenly spread."""
    d2 = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt**2
    if len(d2) < 64:
        return None
    L = 1 << max(8, round(math.log2(max(seg_s / dt, 1.0))))
    L = min(L, 1 << math.floor(math.log2(len(d2))))
    n_seg = min(max_segments, max(2, 2 * -(-len(d2) // L) - 1))
    starts = np.linspace(0, len(d2) - L, n_seg).astype(np.int64)
    win = np.hanning(L)
    segs = np.stack([d2[s : s + L] for s in starts])
    segs -= segs.mean(axis=1, keepdims=True)
    p = np.mean(np.abs(np.fft.rfft(segs * win, axis=1)) ** 2, axis=0) * (dt / np.sum(win**2))
    f = np.asarray(np.fft.rfftfreq(L, dt), dtype=np.float64)
    d2_gain = (2.0 - 2.0 * np.cos(2 * np.pi * f * dt)) / dt**2
    f, p, d2_gain = f[1:], p[1:], d2_gain[1:]
    s_q: F64 = p / d2_gain**2
    return f, s_q, L


def position_noise(x: F64, dt: float) -> float:
    """White position noise σ of ``x`` (n,) from the plateau of its spectrum above 60 % of
    the Nyquist frequency (0 for a signal too short to tell)."""
    spec = _spectrum(x, dt)
    if spec is None:
        return 0.0
    f, s_q, _ = spec
    top = f >= 0.6 * f[-1]
    return float(np.sqrt(max(float(np.median(s_q[top])), 0.0) / dt))


def _split(f: F64, s_q: F64, floor: float = 0.0) -> tuple[F64, F64, float]:
    """The spectrum ``s_q`` at ``f`` split into motion and noise: (S_m, S_n, white level).

    The noise level is the median of the top 40 % of the band; the motion is what stands
    above it, up to the first frequency where the spectrum falls within 3× of it (``floor``:
    the least level, an encoder's quantum² / 12 · dt). Above that
    frequency everything is noise, at its measured (not assumed white) level, so that a
    noise floor shaped by resampling or the controller's own filtering is counted as it is.
    """
    white = max(float(np.median(s_q[f >= 0.6 * f[-1]])), floor)
    low = np.flatnonzero(s_q < 3.0 * white)
    cut = int(low[0]) if low.size else len(f)
    s_m = np.zeros_like(s_q)
    s_m[:cut] = np.clip(s_q[:cut] - white, 0.0, None)
    s_n = s_q.copy()
    s_n[:cut] = white
    return s_m, s_n, white


def _response(c: F64, L: int) -> F64:
    """Real frequency response of the centred taps ``c`` (w,) at ``rfftfreq(L)[1:]``."""
    h = len(c) // 2
    buf = np.zeros(L)
    buf[: h + 1] = c[h:]
    if h:
        buf[-h:] = c[:h]
    out: F64 = np.fft.rfft(buf).real[1:]
    return out


def quantum(x: F64) -> float:
    """The smallest non-zero step between successive raw samples ``x`` (n,): an encoder's
    resolution (0 when the samples never change)."""
    d = np.abs(np.diff(x))
    d = d[d > 0]
    return float(d.min()) if d.size else 0.0


def choose_filter(
    x: F64,
    dt: float,
    orders: tuple[int, ...] = ORDERS,
    max_window_s: float = MAX_WINDOW_S,
    step: float = 0.0,
) -> JointFilter:
    """The Savitzky–Golay filter (order, window) whose predicted acceleration error on the
    positions ``x`` (n,), sampled every ``dt`` s on a uniform grid, is smallest; ``step``
    is the raw samples' quantum (:func:`quantum`), whose noise is a floor."""
    spec = _spectrum(x, dt)
    if spec is None:  # too short to say: the shortest cubic that fits
        w = min(min_window(3), len(x) - (1 - len(x) % 2))
        return JointFilter(3, max(w, 1), dt, 0.0, 0.0, float("nan"))
    f, s_q, L = spec
    s_m, s_n, white = _split(f, s_q, step**2 / 12.0 * dt)
    sigma2 = white / dt
    target = -((2 * np.pi * f) ** 2)
    df = 1.0 / (L * dt)
    w_max = min(len(x), L, round(max_window_s / dt))
    best: tuple[float, int, int, float] | None = None
    for p in orders:
        w_lo = min_window(p)
        if w_lo > w_max:
            continue
        cands = np.unique(np.geomspace(w_lo, max(w_lo, w_max), 24).round().astype(np.int64) | 1)
        for w in cands[cands <= max(w_lo, w_max)]:
            h = _response(savgol_coeffs(int(w), p, deriv=2, delta=dt), L)
            noise2 = 2.0 * float(np.sum(h**2 * s_n)) * df
            err = 2.0 * float(np.sum((h - target) ** 2 * s_m)) * df + noise2
            if best is None or err < best[0]:
                best = (err, p, int(w), math.sqrt(noise2))
    if best is None:
        w = min_window(3)
        return JointFilter(3, w, dt, math.sqrt(sigma2), float("nan"), float("nan"))
    err, p, w, an = best
    return JointFilter(p, w, dt, math.sqrt(sigma2), an, math.sqrt(err))


def fixed_filter(x: F64, dt: float, window_s: float, order: int, step: float = 0.0) -> JointFilter:
    """The filter the user fixed (``--accel-window``), with its noise figures from ``x``."""
    w = odd_window(window_s, dt, order)
    sigma = max(position_noise(x, dt), step / math.sqrt(12.0))
    c = savgol_coeffs(w, order, deriv=2, delta=dt)
    return JointFilter(order, w, dt, sigma, sigma * float(np.linalg.norm(c)), float("nan"))
