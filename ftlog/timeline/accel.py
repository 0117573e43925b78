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

from ftlog.timeline.savgol import savgol_coeffs, savgol_many

F64 = NDArray[np.float64]

ORDERS = (3, 5, 7)
MAX_WINDOW_S = 0.6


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
    adaptive: bool = False  # the window is the longest of an ICI ladder (see ``ladder``)
    #: a coarse encoder's quantum, rad or m (0 when the position's noise is not a coarse
    #: quantum's: see :func:`coarse_quantum`)
    coarse_quantum: float = 0.0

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
    x: F64, dt: float, seg_s: float = 4.0, max_segments: int = 96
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


def position_noise(x: F64, dt: float, beta: float = 0.0) -> float:
    """White position noise σ of ``x`` (n,) from the plateau of its spectrum above 60 % of
    the Nyquist frequency (0 for a signal too short to tell)."""
    spec = _spectrum(x, dt)
    if spec is None:
        return 0.0
    f, s_q, _ = spec
    return float(np.sqrt(_split(f, s_q, dt, 0.0, beta)[2] / dt))


def _split(
    f: F64, s_q: F64, dt: float, floor: float = 0.0, beta: float = 0.0
) -> tuple[F64, F64, float]:
    """The spectrum ``s_q`` at ``f`` split into motion and noise: (S_m, S_n, white level).

    White position noise of level ``σ² dt`` reaches the uniform grid through the linear
    interpolation onto it, which attenuates it by ``A(f) = 1 − 2β (1 − cos 2πf dt)``
    (``β`` the mean of ``u (1 − u)`` over the interpolation weights ``u``: 0 when the samples
    are already on the grid, 1/6 for offsets spread evenly), so the noise level is read from
    the top 40 % of the band divided by ``A``, and is at least ``floor`` (an encoder's
    quantum² / 12 · dt). The motion is what stands above the noise, up to the first
    frequency where the spectrum falls within 3× of it; above that frequency everything is
    noise, at its measured level, so that a floor shaped by the controller's own filtering
    is counted as it is.
    """
    atten = 1.0 - 2.0 * beta * (1.0 - np.cos(2 * np.pi * f * dt))
    top = f >= 0.6 * f[-1]
    white = max(float(np.median(s_q[top] / np.maximum(atten[top], 1e-3))), floor)
    noise = white * atten
    low = np.flatnonzero(s_q < 3.0 * noise)
    cut = int(low[0]) if low.size else len(f)
    s_m = np.zeros_like(s_q)
    s_m[:cut] = np.clip(s_q[:cut] - noise[:cut], 0.0, None)
    s_n = s_q.copy()
    s_n[:cut] = noise[:cut]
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
    beta: float = 0.0,
) -> JointFilter:
    """The Savitzky–Golay filter (order, window) whose predicted acceleration error on the
    positions ``x`` (n,), sampled every ``dt`` s on a uniform grid, is smallest; ``step``
    is the raw samples' quantum (:func:`quantum`), whose noise is a floor; ``beta`` says how
    the interpolation onto the grid shaped the noise (see :func:`_split`)."""
    spec = _spectrum(x, dt)
    if spec is None:  # too short to say: the shortest cubic that fits
        w = min(min_window(3), len(x) - (1 - len(x) % 2))
        return JointFilter(3, max(w, 1), dt, 0.0, 0.0, float("nan"))
    f, s_q, L = spec
    s_m, s_n, white = _split(f, s_q, dt, step**2 / 12.0 * dt, beta)
    sigma2 = white / dt
    target = -((2 * np.pi * f) ** 2)
    df = 1.0 / (L * dt)
    w_max = min(len(x), L, round(max_window_s / dt))
    cands: list[tuple[int, int]] = []
    for p in orders:
        w_lo = min_window(p)
        if w_lo > w_max:
            continue
        ws = np.unique(np.geomspace(w_lo, max(w_lo, w_max), 24).round().astype(np.int64) | 1)
        cands += [(p, int(w)) for w in ws if w <= max(w_lo, w_max)]
    best: tuple[float, int, int, float] | None = None
    if cands:
        # every candidate's frequency response in one FFT call
        taps = np.zeros((len(cands), L))
        for i, (p, w) in enumerate(cands):
            c = savgol_coeffs(w, p, deriv=2, delta=dt)
            h = w // 2
            taps[i, : h + 1] = c[h:]
            if h:
                taps[i, -h:] = c[:h]
        resp = np.fft.rfft(taps, axis=1).real[:, 1:]
        noise = 2.0 * (resp**2 @ s_n) * df
        total = 2.0 * ((resp - target) ** 2 @ s_m) * df + noise
        k = int(np.argmin(total))
        best = (float(total[k]), cands[k][0], cands[k][1], math.sqrt(float(noise[k])))
    if best is None:
        w = min_window(3)
        return JointFilter(3, w, dt, math.sqrt(sigma2), float("nan"), float("nan"))
    err, p, w, an = best
    coarse = coarse_quantum(x, dt, step, math.sqrt(sigma2))
    return JointFilter(p, w, dt, math.sqrt(sigma2), an, math.sqrt(err), True, coarse)


ICI_GAMMA = 3.0
#: an encoder is coarse when the joint's median speed crosses fewer quanta a sample than this
COARSE_QUANTA = 10.0
LADDER_STEPS = 5


def ladder(jf: JointFilter, n: int) -> list[int]:
    """The windows (odd, ascending) among which each sample's is chosen: from twice the
    session's best window (at most ``MAX_WINDOW_S``) down by factors of √2."""
    top = min(2 * jf.window, round(MAX_WINDOW_S / jf.period_s), n - (1 - n % 2))
    top -= 1 - top % 2
    lo = min_window(jf.order)
    out = {jf.window} | {max(lo, round(top / 2 ** (k / 2)) | 1) for k in range(LADDER_STEPS)}
    return sorted(w for w in out if lo <= w <= max(top, lo))


def coarse_quantum(x: F64, dt: float, step: float, sigma: float) -> float:
    """``step`` when it is a coarse encoder's quantum, else 0: the quantum makes the
    position's noise (``step/√12`` over 0.3 of the white ``sigma``) and the joint ``x`` (n,)
    crosses fewer than :data:`COARSE_QUANTA` of it a sample at its median speed. Its error
    is then a sawtooth, not white noise (see :func:`ici_derivatives`)."""
    if step <= 0 or step / math.sqrt(12.0) <= 0.3 * sigma or len(x) < 2:
        return 0.0
    speed = float(np.median(np.abs(np.diff(x)))) / dt
    return step if speed * dt / step < COARSE_QUANTA else 0.0


def ici_derivatives(
    x: F64,
    dt: float,
    order: int,
    windows: list[int],
    sigma: float,
    velocity: bool,
    base: int,
    coarse: float = 0.0,
    clear: NDArray[np.int64] | None = None,
) -> tuple[F64, F64 | None]:
    """Acceleration (and velocity) of ``x`` (n,) with a window chosen per sample by the
    intersection of confidence intervals (Katkovnik's ICI rule): from the shortest window
    up, the longest whose ±Γσ intervals still all intersect. Where the motion is smooth the
    longest window wins (least noise); at a transient (a motion's start, a jerk) the longer
    windows' bias moves their estimates out of the shorter ones' intervals, and a short
    window is kept there. Within half the longest window of either end, where the longer
    windows are not centred, the session's best window ``base`` (one of ``windows``) gives
    the estimate on its own.

    A coarse encoder's quantum ``q`` (``coarse``, from :func:`coarse_quantum`) leaves an
    error that is not white: a sawtooth ``|e| ≤ q/2`` whose wraps are steps, slow wherever
    the joint moves slowly or near a whole number of quanta a sample. The windows disagree
    by it, which the rule would take for a transient and answer with the shortest, noisiest
    window. Each window's interval is then its hard bound, ``q/2 · ‖c‖₁``, plus ``Γσ‖c‖₂``
    for the noise beyond the quantum's; and since a transient is harder to tell from that,
    the longest window is the session's best (``base``), not the ladder's top.

    ``clear`` (n,), when given, is each sample's distance to the nearest acceleration step
    (:mod:`ftlog.timeline.accel_steps`), samples: no window longer than the shortest reaches
    across one (those samples are fitted across the steps afterwards).
    """
    quantum = coarse
    quantized = quantum > 0
    if quantized and base in windows:  # no window longer than the session's best: see above
        windows = [w for w in windows if w <= base]
    accs = savgol_many(x, windows, order, 2, dt)  # one FFT per block for every window
    vels = savgol_many(x, windows, order, 1, dt) if velocity else None
    k_base = windows.index(base) if base in windows else 0
    extra = math.sqrt(max(sigma**2 - quantum**2 / 12.0, 0.0)) if quantized else sigma

    def half_width(k: int) -> float:
        c = savgol_coeffs(windows[k], order, 2, dt)
        bound = 0.5 * quantum * float(np.abs(c).sum()) if quantized else 0.0
        return ICI_GAMMA * extra * float(np.linalg.norm(c)) + bound

    a_best = accs[0].copy()
    v_best = vels[0].copy() if vels is not None else None
    lo, hi = a_best - half_width(0), a_best + half_width(0)
    alive = np.ones(len(x), bool)
    for k in range(1, len(windows)):
        a = accs[k]
        hw = half_width(k)
        np.maximum(lo, a - hw, out=lo)
        np.minimum(hi, a + hw, out=hi)
        alive &= lo <= hi
        if clear is not None:
            alive &= clear > windows[k] // 2
        np.copyto(a_best, a, where=alive)
        if v_best is not None and vels is not None:
            np.copyto(v_best, vels[k], where=alive)
    edge_a = accs[k_base]
    edge_v = vels[k_base] if vels is not None else None
    h = min(windows[-1] // 2, len(x) // 2)
    if h:
        a_best[:h], a_best[-h:] = edge_a[:h], edge_a[-h:]
        if v_best is not None and edge_v is not None:
            v_best[:h], v_best[-h:] = edge_v[:h], edge_v[-h:]
    return a_best, v_best


def fixed_filter(
    x: F64, dt: float, window_s: float, order: int, step: float = 0.0, beta: float = 0.0
) -> JointFilter:
    """The filter the user fixed (``--accel-window``), with its noise figures from ``x``."""
    w = odd_window(window_s, dt, order)
    sigma = max(position_noise(x, dt, beta), step / math.sqrt(12.0))
    c = savgol_coeffs(w, order, deriv=2, delta=dt)
    return JointFilter(order, w, dt, sigma, sigma * float(np.linalg.norm(c)), float("nan"))
