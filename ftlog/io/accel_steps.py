"""Steps in a joint's acceleration, found in its positions, and the derivatives beside them.

A controller that moves a joint along a trapezoidal velocity profile (most industrial
point-to-point moves) switches its acceleration at instants: from zero to a constant at a
move's start, to zero at its cruise, to the opposite constant, to zero at its stop. Between
those instants the position is a quadratic; across them it is only once differentiable. No
centred polynomial window follows such a step: within half a window of it every estimate
smears it over the window, so a 3 rad/s² step becomes a predicted wrench ramp a window long
that the sensor never saw (a false contact at every start and stop).

Here, for the joints of one time line on their uniform grid:

1. **Find the steps** (:func:`find_steps`). At every sample, how much a step in
   acceleration ``(τ)₊²`` at the centre of the ±``half`` window lowers a cubic's residual
   there: one filter's output squared, in units of each joint's white noise σ², pooled over
   the joints (a move starts and stops them together). Where that passes χ²_J at
   :data:`P_FALSE` and is the most within ``half`` samples, the step is placed where it
   lowers the residuals most (within half of ``half``, then to a sixteenth of a sample),
   and kept only if a smooth junction there (jerk and snap free to change: where a smooth
   ramp starts) does not explain the window within :data:`MARGIN` as well.
2. **Keep every window off them.** The adaptive windows (:func:`ftlog.io.accel.ici_derivatives`)
   are limited to half-widths shorter than the distance to the nearest step.
3. **Fit across them** (:func:`fit_across`). Every sample within ``half`` of a step takes
   the second (and first) derivative of a least-squares quadratic through the ±``half``
   samples around it in which each step inside (one or two) adds a ``(τ − τₖ)₊²`` term:
   position and velocity continuous, the acceleration free to step there.
4. **Frames on the step's side** (:func:`side_of_step`). A wrench frame between the two
   joint samples around a step takes the acceleration of its side, not their mean.

Smooth motion (sines, splines) has no such step at the noise level and is left as it was;
so is a joint whose error is a coarse encoder's sawtooth (see
:func:`ftlog.io.accel.coarse_quantum`), which is not white noise.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ftlog.io.savgol import correlate_valid

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: half the window in which a step is looked for and fitted across, s
HALF_S = 0.1
#: fewest samples either side of the centre (a quadratic and a step: four parameters)
MIN_HALF = 4
#: the chance per sample that white noise alone passes for a step
P_FALSE = 1e-6
#: a joint takes a step found in the pooled evidence when its own passes this chance
P_JOINT = 1e-3
#: how much more than a smooth junction a step must lower the residual (noise units): a
#: step fitted where the motion is smooth costs far more than a step missed
MARGIN = 10.0
#: the polynomial joined across the steps (two: pieces of constant acceleration)
FIT_ORDER = 2
#: positions whose noise is below this (rad or m) are taken to have this much: a float
#: signal with no noise at all would otherwise make every curvature a step
SIGMA_FLOOR = 1e-8


def chi2_quantile(dof: int, p: float) -> float:
    """χ²'s upper ``p`` quantile with ``dof`` degrees of freedom (no scipy at run time):
    bisection on the survival function, in closed form for whole degrees of freedom."""
    lo, hi = 0.0, 1.0
    while _chi2_sf(hi, dof) > p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _chi2_sf(mid, dof) > p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _chi2_sf(x: float, dof: int) -> float:
    """P(χ²_dof > x): ``e^{-x/2} Σ (x/2)^k / k!`` over k < dof/2 for even dof; for odd,
    ``erfc(√(x/2))`` plus the half-integer terms."""
    h = 0.5 * x
    if dof % 2 == 0:
        term, total = 1.0, 1.0
        for k in range(1, dof // 2):
            term *= h / k
            total += term
        return math.exp(-h) * total
    total = math.erfc(math.sqrt(h))
    term = math.sqrt(h) * 2.0 / math.sqrt(math.pi)
    for k in range(1, (dof + 1) // 2):
        total += math.exp(-h) * term
        term *= h / (k + 0.5)
    return total


def half_width(period_s: float) -> int:
    """:data:`HALF_S` in samples of ``period_s``, at least :data:`MIN_HALF`."""
    return max(MIN_HALF, round(HALF_S / period_s))


@lru_cache(maxsize=16)
def _detector(half: int) -> F64:
    """The unit filter (2·half + 1,) whose squared output is how much a step in
    acceleration ``(τ)₊²`` at the window's centre lowers a cubic's residual there (the
    column made orthogonal to the cubics)."""
    tau = np.arange(-half, half + 1) / half
    q0, _ = np.linalg.qr(np.stack([tau**0, tau, tau**2, tau**3], axis=1))
    col = np.clip(tau, 0.0, None) ** 2
    r = col - q0 @ (q0.T @ col)
    out: F64 = r / np.linalg.norm(r)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=16)
def _movers(half: int) -> tuple[F64, F64, F64]:
    """A window's cubics, as an orthonormal basis (2·half + 1, 4); at every offset δ within
    half of ``half`` from its centre, the step in acceleration ``(τ − δ)₊²`` made orthogonal
    to them, of unit norm (D, 2·half + 1), and the smooth junction (the jerk and the snap
    stepping: ``(τ − δ)₊³`` and ``(τ − δ)₊⁴``) as an orthonormal pair (D, 2·half + 1, 2)."""
    tau = np.arange(-half, half + 1) / half
    q0, _ = np.linalg.qr(np.stack([tau**0, tau, tau**2, tau**3], axis=1))
    d = np.arange(-(half // 2), half // 2 + 1) / half

    def units(power: int) -> F64:
        cols = np.clip(tau[None, :] - d[:, None], 0.0, None) ** power
        r: F64 = cols - (cols @ q0) @ q0.T
        return r

    acc = units(2)
    acc /= np.linalg.norm(acc, axis=1, keepdims=True)
    # the smooth junction: the jerk and the snap free to step (two columns per offset)
    smooth, _ = np.linalg.qr(np.stack([units(3), units(4)], axis=2))
    return q0, acc, smooth


def find_steps(x: F64, sigma: F64, half: int) -> list[F64]:
    """The acceleration steps of the joints ``x`` (n, J), sampled together on one uniform
    grid, each with white noise ``sigma`` (J,): per joint, their positions (ascending, in
    samples of the grid, to a sixteenth), at least ``half`` from either end.

    The joints of one move start and stop together, so the evidence is pooled, each joint's
    in units of its own noise: a step is where a step in acceleration at the centre of the
    ±``half`` window lowers the joints' cubic residuals by more than white noise would
    (χ²_J at :data:`P_FALSE`), most within ``half`` samples. It is then placed, within half
    of ``half``, where a step lowers them most, and kept only if a smooth junction (the jerk
    and the snap free to change, as where a smooth ramp starts: the adaptive windows follow
    that well enough) does not lower them within :data:`MARGIN` as much; it is the step of
    those joints whose own evidence there passes χ²₁ at :data:`P_JOINT`. Last, each is
    moved within half a sample to where the pooled step lowers the residuals most (the
    frames between two joint samples then take the side of the step they are on)."""
    n, nj = x.shape
    none = [np.zeros(0) for _ in range(nj)]
    if n < 4 * half + 1 or nj == 0:
        return none
    k_acc = _detector(half)
    s2 = np.maximum(sigma, SIGMA_FLOOR) ** 2
    xc = x - x[n // 2]  # (the filters ignore a constant; this keeps the FFT's error small)
    gain = np.zeros(n - 2 * half)  # centres half … n − half − 1
    for c in range(nj):
        (a,) = correlate_valid(np.ascontiguousarray(xc[:, c]), [k_acc])
        gain += a * a / s2[c]
    over = gain > chi2_quantile(nj, P_FALSE)
    cand = np.flatnonzero(over)
    if not len(cand):
        return none
    g = np.where(over, gain, 0.0)
    pad = np.concatenate((np.zeros(half), g, np.zeros(half)))
    around = pad[cand[:, None] + np.arange(2 * half + 1)[None, :]]
    peaks = cand[g[cand] >= around.max(axis=1)]
    if len(peaks) > 1:  # a flat top's twins: the first of each
        peaks = peaks[np.concatenate(([True], np.diff(peaks) > half))]
    q0, acc_u, smooth_u = _movers(half)
    win = peaks[:, None] + np.arange(2 * half + 1)[None, :]  # windows centred half on
    by_acc = np.zeros((len(peaks), acc_u.shape[0]))  # (peaks, offsets): RSS lowered, pooled
    by_smooth = np.zeros_like(by_acc)
    own = []
    for c in range(nj):
        rows = xc[win, c]
        resid = rows - (rows @ q0) @ q0.T
        mine = (resid @ acc_u.T) ** 2 / s2[c]
        own.append(mine)
        by_acc += mine
        by_smooth += (np.einsum("pr,drk->pdk", resid, smooth_u) ** 2).sum(axis=2) / s2[c]
    best = np.argmax(by_acc, axis=1)
    at_best = np.arange(len(peaks))
    top = by_acc[at_best, best]
    keep = (top > chi2_quantile(nj, P_FALSE)) & (top > by_smooth.max(axis=1) + MARGIN)
    kept = np.flatnonzero(keep)
    if len(kept) > 1:  # two peaks moved onto one step: the first
        moved = peaks[kept] + best[kept]
        kept = kept[np.concatenate(([True], np.diff(moved) > half // 2))]
    shift = _fraction(xc, win[kept], s2, best[kept] - half // 2, q0, half)
    where = peaks[kept] + half + (best[kept] - half // 2) + shift
    out = []
    for c in range(nj):
        mine = own[c][kept, best[kept]] > chi2_quantile(1, P_JOINT)
        out.append(where[mine].astype(np.float64))
    return out


SUBSTEPS = 16


def _fraction(xc: F64, win: NDArray[np.intp], s2: F64, offset: I64, q0: F64, half: int) -> F64:
    """For each step (windows ``win`` (k, 2·half + 1) of the joints ``xc`` (n, J), whole
    offset ``offset`` (k,) from the windows' centres): the shift within half a sample, in
    sixteenths, at which the step lowers the pooled residual most (k,)."""
    if not len(offset):
        return np.zeros(0)
    tau = np.arange(-half, half + 1) / half
    f = np.arange(-SUBSTEPS // 2, SUBSTEPS // 2 + 1) / SUBSTEPS
    d = (offset[:, None] + f[None, :]) / half  # (k, F)
    cols = np.clip(tau[None, None, :] - d[:, :, None], 0.0, None) ** 2
    cols -= (cols @ q0) @ q0.T
    cols /= np.linalg.norm(cols, axis=2, keepdims=True)
    score = np.zeros(d.shape)
    for c in range(xc.shape[1]):
        rows = xc[win, c]
        resid = rows - (rows @ q0) @ q0.T
        score += np.einsum("kr,kfr->kf", resid, cols) ** 2 / s2[c]
    out: F64 = f[np.argmax(score, axis=1)]
    return out


def distance(n: int, at: F64) -> I64:
    """Samples from each of ``n`` samples to the nearest of the steps ``at`` (ascending,
    grid positions); a distance beyond any window where there is none."""
    if not len(at):
        return np.full(n, np.iinfo(np.int64).max // 4, np.int64)
    steps = np.round(at).astype(np.int64)
    i = np.arange(n)
    j = np.searchsorted(steps, i)
    right = steps[np.minimum(j, len(steps) - 1)]
    left = steps[np.maximum(j - 1, 0)]
    out: I64 = np.minimum(np.abs(right - i), np.abs(i - left))
    return out


#: a step farther from the centre than this share of the half-window cuts the window
#: there instead (a step column with a few samples past it is nearly a polynomial: the fit
#: would amplify the noise)
EDGE_SHARE = 0.75


def _taps(half: int, offsets: I64, deriv: int, period_s: float) -> F64:
    """Taps (k, 2·half + 1) giving the ``deriv``-th derivative at the centre of the
    least-squares polynomial of :data:`FIT_ORDER` with a step ``(τ − τⱼ)₊²`` at each of the
    offsets (k, m) (samples from the centre, inside the window); a step beyond
    :data:`EDGE_SHARE` of the half-window drops the samples past it instead."""
    tau = np.arange(-half, half + 1) / half
    d = offsets / half  # (k, m)
    k, m = d.shape
    p = FIT_ORDER + 1
    cols = np.empty((k, len(tau), p + m))
    for j in range(p):
        cols[:, :, j] = tau**j
    cols[:, :, p:] = np.clip(tau[None, :, None] - d[:, None, :], 0.0, None) ** 2
    row = np.zeros((k, p + m))
    row[:, deriv] = math.factorial(deriv)
    past = np.clip(-d, 0.0, None)  # a step left of the centre acts on it
    row[:, p:] = (2.0 * past) if deriv == 1 else (2.0 * (d < 0))
    far = np.abs(d) > EDGE_SHARE
    weight = np.ones((k, len(tau)))
    for j in range(m):
        left = far[:, j] & (d[:, j] < 0)
        right = far[:, j] & (d[:, j] > 0)
        weight[left] *= tau[None, :] >= d[left, j, None]
        weight[right] *= tau[None, :] < d[right, j, None]
    cols[:, :, p:] *= ~far[:, None, :]
    row[:, p:] *= ~far
    wc = cols * weight[:, :, None]
    gram = np.einsum("krc,krd->kcd", wc, cols)
    gram[:, np.arange(p, p + m), np.arange(p, p + m)] += far  # (a dropped column: inert)
    z = np.linalg.solve(gram, row[:, :, None])[:, :, 0]
    out: F64 = np.einsum("krc,kc->kr", wc, z) / (half * period_s) ** deriv
    return out


def fit_across(
    x: F64,
    at: F64,
    half: int,
    reach: int,
    period_s: float,
    acc: F64,
    vel: F64 | None,
) -> None:
    """Overwrite ``acc`` (and ``vel``) of ``x`` (n,) within ``reach`` samples of a step
    with the fits across the steps ``at`` (grid positions, each taken at its nearest
    sample; see the module's text); the rare sample whose window holds three steps or more
    keeps its value."""
    n = len(x)
    if not len(at):
        return
    steps = np.round(at).astype(np.int64)
    near = distance(n, at) <= reach
    near[:half], near[n - half :] = False, False
    idx = np.flatnonzero(near)
    # the steps strictly inside each sample's window (one at its very edge adds nothing)
    lo = np.searchsorted(steps, idx - half + 1)
    hi = np.searchsorted(steps, idx + half - 1, side="right")
    count = hi - lo
    win = np.arange(-half, half + 1)
    for m in (0, 1, 2):
        sel = count == m
        if not sel.any():
            continue
        at = idx[sel]
        if m:
            offs = np.stack([steps[lo[sel] + j] - at for j in range(m)], axis=1)
            keys, inv = np.unique(offs, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
        else:  # no step inside the window: the plain quadratic
            keys, inv = np.zeros((1, 0), np.int64), np.zeros(len(at), np.intp)
        ka = _taps(half, keys, 2, period_s)
        kv = _taps(half, keys, 1, period_s) if vel is not None else None
        for chunk in range(0, len(at), 4096):
            part = slice(chunk, chunk + 4096)
            rows = x[at[part, None] + win[None, :]]
            rows = rows - rows[:, half : half + 1]  # (the taps ignore a constant)
            acc[at[part]] = np.einsum("ij,ij->i", rows, ka[inv[part]])
            if vel is not None and kv is not None:
                vel[at[part]] = np.einsum("ij,ij->i", rows, kv[inv[part]])


def side_of_step(
    t_frames: I64, acc_frames: F64, t_grid: F64, acc_grid: F64, at: F64, period: float
) -> None:
    """Frames ``t_frames`` (m,) whose accelerations ``acc_frames`` (m,) were interpolated
    between the two grid samples around a step ``at`` (grid positions; the grid
    ``t_grid`` (n,) with accelerations ``acc_grid`` (n,), ``period`` apart) take the side
    of the step they are on instead: the acceleration a sample before it, or after it.
    Interpolated, a 3 rad/s² step would be a spike of half of it on the frames between."""
    if not len(at) or len(t_grid) < 3:
        return
    k = np.clip(np.round(at).astype(np.int64), 1, len(t_grid) - 2)
    t_step = t_grid[0] + at * period
    lo = np.searchsorted(t_frames, t_grid[k - 1], side="right")
    hi = np.searchsorted(t_frames, t_grid[k + 1], side="left")
    for j in range(len(k)):  # a loop over steps (a few a second), not over frames
        seg = slice(lo[j], hi[j])
        before = t_frames[seg] < t_step[j]
        acc_frames[seg] = np.where(before, acc_grid[k[j] - 1], acc_grid[k[j] + 1])
