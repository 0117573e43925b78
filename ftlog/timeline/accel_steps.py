"""Steps and kinks in the joints' motion, found in their positions, and the derivatives
beside them.

A controller that moves a joint along a trapezoidal velocity profile (most industrial
point-to-point moves) switches its acceleration at instants: from zero to a constant at a
move's start, to zero at its cruise, to the opposite constant, to zero at its stop. Between
those instants the position is a quadratic; across them it is only once differentiable. No
centred polynomial window follows such a step: within half a window of it every estimate
smears it over the window, so a 3 rad/s² step becomes a predicted wrench ramp a window long
that the sensor never saw (a false contact at every start and stop). A smooth ramp (a
quintic that starts a motion from rest, or ends it) is twice differentiable where it starts
and ends, but its jerk steps there: the adaptive windows shorten about it, and their noise
was most of a moving robot's predicted wrench error.

Here, for the joints of one time line on their uniform grid (:func:`find_junctions`):

1. **Find the candidates.** At every sample, how much a step in acceleration ``(τ)₊²`` at
   the centre of the ±``half`` window (0.1 s) lowers a cubic's residual there: one filter's
   output squared, in units of each joint's white noise σ², pooled over the joints (a move
   starts and stops them together). Where that passes χ²_J at :data:`P_FALSE`, most within
   ``half`` samples, is a candidate, climbed (on the raw windows) to where the centred step
   explains the most; so is a peak highest within ``half / 2`` near a step (a short
   cruise's first step, under the second's skirt), and one highest within ``half / 4``
   that windows half as long take for a step, where it and the step beside it explain
   the window together beyond either alone and beyond a smooth junction.
2. **Step or kink.** A candidate is a step if a smooth junction (jerk and snap free to
   change) does not explain its window within :data:`MARGIN` as well, and if over twice the
   window a quintic joined there with its acceleration free beats one with only its jerk
   free, beyond χ²_J and by :data:`STEP_SHARE` of what the junction explains (in that
   window, or in one that stops short of the other steps). Otherwise a kink, placed to a
   sixteenth of a sample where that junction beats a plain quintic most. A smooth junction
   between two peaks of windows half as long is two steps where a quadratic joined at both
   explains the window by :data:`MARGIN` more (a cruise of 0.07–0.14 s).
3. **Keep every window off the steps.** The adaptive windows
   (:func:`ftlog.timeline.accel.ici_derivatives`) are limited to half-widths shorter than the
   distance to the nearest step.
4. **Fit across them.** Every sample within ``half`` of a step takes the derivatives of a
   least-squares quadratic through the ±``half`` samples around it in which each step
   inside (one or two) adds a ``(τ − τₖ)₊²`` term (:func:`fit_across`): position and
   velocity continuous, the acceleration free to step there; and the wrench frames between
   the two joint samples around a step take the acceleration of their side
   (:func:`side_of_step`). Every sample within ``half`` of a kink takes those of a quintic
   through twice the window joined at the kink to another whose jerk may step
   (:func:`fit_kinks`).
5. **Fit the pieces whole.** Between two steps the motion is one quadratic: every sample
   strictly between two of the time line's steps takes the derivatives of one quadratic
   through the whole piece where it leaves white noise (:func:`fit_pieces`); a piece that
   does not holds a step the search missed, looked for there (:func:`_missed_steps`).

Smooth motion between them is left to the adaptive windows; so is a joint whose error is a
coarse encoder's sawtooth (see :func:`ftlog.timeline.accel.coarse_quantum`), which is not white
noise. Every decision is taken on the raw windows of the grid, so a block of a long session
finds what the whole finds.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from ftlog.timeline.savgol import correlate_valid
from ftlog.timeline.sliding import running_min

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
#: in the wide window, the least share of what a junction explains that a free
#: acceleration must add for a step: a true step of a move leaves 1–4 % of it to the free
#: acceleration (at 79 Hz to 1 kHz; a tenth under 0.9 %), a smooth ramp's kink 0.002–0.1 %
#: in a window centred on it, up to 0.43 % in one that has it near an end
STEP_SHARE = 0.006
#: the kinks' window, in half-windows of the steps' either side of the centre
KINK_WIDTH = 2
#: the polynomial joined across the steps (two: pieces of constant acceleration)
FIT_ORDER = 2
#: where more than this share of the windows pass for a step's candidate, the cubics miss
#: the motion everywhere by more than the noise: the noise figure does not describe it (a
#: random walk) and nothing is looked for (point-to-point moves: 0.26–0.39)
MOST_OVER = 0.6
#: steps and kinks are placed to this fraction of a sample
SUBSTEPS = 16
#: positions whose noise is below this (rad or m) are taken to have this much: a float
#: signal with no noise at all would otherwise make every curvature a step
SIGMA_FLOOR = 1e-8


@lru_cache(maxsize=256)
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


@lru_cache(maxsize=64)
def _junction(
    width: int, degree: int, powers: tuple[int, ...], shifts: tuple[float, ...]
) -> tuple[F64, F64]:
    """For the ±``width`` window: its polynomials of ``degree`` as an orthonormal basis
    (2·width + 1, degree + 1), and what a junction at each of ``shifts`` (samples from the
    centre, D of them) adds to them: ``(τ − δ)₊ᵖ`` for each of ``powers``, made orthonormal
    and orthogonal to the polynomials (D, 2·width + 1, len(powers)). Read-only, cached."""
    tau = np.arange(-width, width + 1) / width
    d = np.asarray(shifts, np.float64) / width
    poly = np.stack([tau**j for j in range(degree + 1)], axis=1)
    up = np.clip(tau[None, :, None] - d[:, None, None], 0.0, None) ** np.asarray(powers, float)
    q, _ = np.linalg.qr(np.concatenate([np.broadcast_to(poly, (len(d), *poly.shape)), up], 2))
    out = (np.ascontiguousarray(q[0, :, : degree + 1]), np.ascontiguousarray(q[:, :, degree + 1 :]))
    for arr in out:
        arr.setflags(write=False)
    return out


def _near(width: int) -> tuple[float, ...]:
    """The whole offsets within half of ``width`` from a window's centre."""
    return tuple(float(o) for o in range(-(width // 2), width // 2 + 1))


#: the sixteenths of a sample within half a sample
_SIXTEENTHS = tuple(float(f) / SUBSTEPS for f in range(-SUBSTEPS // 2, SUBSTEPS // 2 + 1))
#: the powers of a step in acceleration, and of the smooth junctions (a cubic's: jerk and
#: snap free to step; a quintic's: its jerk and what follows)
_STEP, _SMOOTH, _KINK, _KINK_STEP = (2,), (3, 4), (3, 4, 5), (2, 3, 4, 5)
_SMOOTH_P = np.asarray(_SMOOTH, np.float64)


@dataclass(frozen=True)
class Junctions:
    """Where the motion of one time line's joints is not smooth (grid positions).

    Attributes
    ----------
    steps : list of ndarray
        Per joint (the columns given), its steps in acceleration, ascending, to a
        sixteenth of a sample.
    kinks : ndarray
        Smooth junctions where the jerk steps (a quintic ramp's start or end), every joint's
        at once, ascending, to a sixteenth of a sample.
    spread : list of ndarray
        Per joint, the standard deviation of each step's instant (samples), from how the
        evidence falls off about it (empty: none known).
    """

    steps: list[F64]
    kinks: F64
    spread: list[F64] = field(default_factory=list)


def _spread(score: F64) -> F64:
    """The standard deviation (samples, k,) of the instant at which each row of ``score``
    (k, F: the χ² a step explains at each sixteenth of a sample) peaks: χ² falls by
    ``(δ − δ*)² / σ²`` about its top, so the fall to the sixteenths either side is
    ``2 h² / σ²`` (at an end of the row, twice the fall to its one side); half a sample
    where nothing falls."""
    k, f = score.shape
    i = np.argmax(score, axis=1)
    rows = np.arange(k)
    top = score[rows, i]
    left = top - score[rows, np.maximum(i - 1, 0)]
    right = top - score[rows, np.minimum(i + 1, f - 1)]
    fall = np.where(i == 0, 2 * right, np.where(i == f - 1, 2 * left, left + right))
    h = 1.0 / SUBSTEPS
    out: F64 = np.where(fall > 0, h * np.sqrt(2.0 / np.maximum(fall, 1e-300)), 0.5)
    return np.minimum(out, 0.5)


def _sixteenth(score: F64) -> F64:
    """The sixteenth of a sample (k,) at which each row of ``score`` (k, F) peaks."""
    out: F64 = np.asarray(_SIXTEENTHS)[np.argmax(score, axis=1)]
    return out


def find_junctions(x: F64, sigma: F64, half: int) -> Junctions:
    """The steps in acceleration and the kinks of the joints ``x`` (n, J), sampled together
    on one uniform grid, each with white noise ``sigma`` (J,); see the module's text. A
    candidate the short window gives to a smooth junction is judged in the wide window
    where it is (a step the short window could not tell, when it passes χ²_J with the
    margin), else climbed there to its kink. A step is the step of those joints whose own
    evidence passes χ²₁ at :data:`P_JOINT`, placed to a sixteenth of a sample."""
    n, nj = x.shape
    none = Junctions([np.zeros(0) for _ in range(nj)], np.zeros(0), [np.zeros(0)] * nj)
    if n < 4 * half + 1 or nj == 0:
        return none
    offs = _near(half)
    centre = half // 2  # the offset δ = 0 among them
    acc_u = _junction(half, 3, _STEP, offs)[1]
    _, smooth_u = _junction(half, 3, _SMOOTH, offs)
    centred = acc_u[centre : centre + 1]
    s2 = np.maximum(sigma, SIGMA_FLOOR) ** 2
    xc = x - x[n // 2]  # (the filters ignore a constant; this keeps the FFT's error small)
    a = correlate_valid(xc, centred[0, :, 0])  # (n − 2·half, J): centres half … n − half − 1
    gain = (a * a) @ (1.0 / s2)

    over = gain > chi2_quantile(nj, P_FALSE)
    cand = np.flatnonzero(over)
    if not len(cand) or len(cand) > MOST_OVER * len(gain):
        return none  # (too many: the cubics miss everywhere, the noise figure is not this)
    g = np.where(over, gain, 0.0)
    peaks, hidden = _peaks(cand, g, half), _peaks(cand, g, half // 2)
    by_step = _peaks(cand, g, max(1, half // 4))

    def acc_score(c: NDArray[np.intp]) -> F64:  # the step at each window's centre
        return _pooled(x, s2, c, half, centred)[0][..., 0]

    def judged(p: I64) -> tuple[I64, F64, I64, F64]:
        """Candidates ``p`` (centres in the gain's index) climbed to where a centred step
        explains the most (the same in a block of a long session as in the whole: raw
        windows, not the FFT's rounding, decide); where they are, what the step explains,
        and the best smooth junction's offset and what it explains."""
        at = _climb(acc_score, p + half, half, half // 2, n)
        (by_smooth,) = _pooled(x, s2, at, half, smooth_u)
        best = np.argmax(by_smooth, axis=1)
        return at, acc_score(at), best, by_smooth[np.arange(len(at)), best]

    at, top, smooth_best, smooth_top = judged(peaks)
    step = (top > chi2_quantile(nj, P_FALSE)) & (top > smooth_top + MARGIN)
    stepped, taken = at[step], at  # the short window's steps; every candidate's place
    # a step's skirt (a window wide) hides a peak within a window of it: a short cruise's
    # first step, 0.11 s before its second. The peaks of half a window within two of a step
    # are judged too (a step's sidelobes climb onto it), and kept where they are steps
    hidden = np.setdiff1d(hidden, peaks)
    if len(hidden) and step.any():
        near = distance(len(g), (stepped - half).astype(np.float64))[hidden] <= 2 * half
        h_at, h_top, _, h_smooth = judged(hidden[near])
        new = (h_top > chi2_quantile(nj, P_FALSE)) & (h_top > h_smooth + MARGIN)
        new &= distance(n, at.astype(np.float64))[h_at] > half // 2
        stepped, taken = np.concatenate((stepped, h_at[new])), np.concatenate((at, h_at[new]))
    # nearer still (a climb would go up the step's skirt): a step with that step, where the
    # two explain what neither does alone
    extra = _paired_with(x, s2, np.setdiff1d(by_step, peaks) + half, stepped, taken, half)
    stepped = np.concatenate((stepped, extra))
    step_sure = chi2_quantile(nj, P_FALSE)
    kink_sure = chi2_quantile(3 * nj, P_FALSE)
    # the short window's steps, confirmed in the wide one: a kink there is no step
    sure = _wide_look(x, s2, stepped, half, False)
    kinked = sure.inside & ~_is_step(sure, step_sure)
    if kinked.any():  # in a window that stops short of the other steps, a step after all?
        apart = _wide_look(x, s2, stepped[kinked], half, False, stepped)
        kinked[np.flatnonzero(kinked)[apart.inside & _is_step(apart, step_sure)]] = False
    keep_kink = kinked & (sure.kink_by > kink_sure)
    kinks = [sure.kink_at[keep_kink]]
    strength = [sure.kink_by[keep_kink]]
    steps_at = stepped[~kinked]
    # the others: a smooth junction, or a step the short window could not tell from one
    other = ~step & (smooth_top > chi2_quantile(2 * nj, P_FALSE))
    # a short cruise (under about a window): its two steps, in one window, pass for a smooth
    # junction between them. Windows half as long see them apart: two steps or more there
    # are the motion's, and no kink is looked for
    pairs, paired = _close_steps(x, s2, at[other], half)
    other[np.flatnonzero(other)[paired]] = False
    steps_at = np.concatenate((steps_at, pairs))
    start = at[other] + smooth_best[other] - centre
    here = _wide_look(x, s2, start, half, False)  # a step where the candidate is
    late_step = here.inside & _is_step(here, step_sure + MARGIN)
    late = _climb(acc_score, here.step_at[late_step], half, half // 2, n)
    # else a kink near it (the windows the climb stays in judged above already)
    look = _wide_look(x, s2, start[~late_step], half, True, None, here.take(~late_step))
    keep_kink = look.inside & (look.kink_by > kink_sure)
    kinks.append(look.kink_at[keep_kink])
    strength.append(look.kink_by[keep_kink])
    kinks_at = _apart(np.concatenate(kinks), np.concatenate(strength), half)
    if len(kinks_at) and len(late):  # a kink within the short window explains it
        late = late[distance(n, kinks_at)[late] > half]
    at = np.unique(np.concatenate((steps_at, late)))
    if len(at) > 1:  # two candidates moved onto one step: the first
        at = at[np.concatenate(([True], np.diff(at) > _short(half) // 2))]
    at = at[(at >= half) & (at < n - half)]
    # to a sixteenth of a sample, then each joint's own evidence there: in the window of
    # ±half, or of half that where another step is nearer
    gap = np.diff(at, prepend=-(2 * half), append=n + 2 * half)
    lone = np.minimum(gap[:-1], gap[1:]) > half
    where = at.astype(np.float64)
    spread = np.zeros(len(at))
    joint_ok = np.zeros((nj, len(at)), bool)
    for h, rows in ((half, lone), (_short(half), ~lone)):
        if not rows.any():
            continue
        one = _junction(h, 3, _STEP, (0.0,))[1]
        if h != half:  # placed in the short windows, which see each step alone
            at[rows] = _climb(_centred_step(x, s2, h), at[rows], h, h // 2, n)
            where[rows] = at[rows]
        frac = _junction(h, 3, _STEP, _SIXTEENTHS)[1]
        by_frac, mine = _by_joint(x, s2, at[rows], h, frac, one)
        by_frac = by_frac.sum(axis=1)
        where[rows] += _sixteenth(by_frac)
        spread[rows] = _spread(by_frac)
        passed = mine[:, :, 0] > chi2_quantile(1, P_JOINT)  # (k, J)
        joint_ok[:, rows] = passed.T
    if len(where):
        where, spread = _refine(x, s2, where, spread, half)
        where, spread, joint_ok, missed = _missed_steps(x, s2, where, spread, joint_ok, half)
        if len(kinks_at) and len(missed):  # a step taken for a kink: the step
            kinks_at = kinks_at[distance(n, missed)[_nearest(kinks_at)] > half]
    return Junctions([where[ok] for ok in joint_ok], kinks_at, [spread[ok] for ok in joint_ok])


#: the finest instants tried about a step, in a sixteenth's parts: four each side of the
#: sixteenth's quarter nearest the top (tried first, four each side of the sixteenth)
_FINE = 16
#: the refined step keeps this many samples off its neighbours' (their own samples' share)
_APART = 1
#: the most a step's refinement reaches either side, in half-windows (a move's ramp,
#: cruise or dwell lasts 0.07–1 s: the whole of it, where the window of ±half saw 0.1 s;
#: the instant's noise falls as the reach's 1.5th power. 0.4 s → 0.8 s: the steps' median
#: error 4.4 → 3.2 µs at 500 Hz, 10.5 → 7.3 µs at 79 Hz; 1.2 s no better)
REACH = 8


def _refine(
    x: F64,
    s2: F64,
    where: F64,
    spread: F64,
    half: int,
    only: NDArray[np.bool_] | None = None,
    near: bool = True,
) -> tuple[F64, F64]:
    """The steps ``where`` (grid positions, ascending, to a sixteenth) placed between the
    sixteenths, with their spread (samples): in the ±:data:`REACH` · ``half`` samples about
    each, cut :data:`_APART` short of the steps either side (between two steps the motion
    is one quadratic), the instant where a quadratic joined to another (position and
    velocity continuous, the acceleration free to step) leaves the least, pooled over the
    joints ``x`` (n, J) in noise units (``s2`` (J,)): tried in quarters of a sixteenth, then
    in a sixteenth of that about the best, each time to the top of the parabola through
    the best and its neighbours. A move's step is placed so to microseconds (5 µs median at
    500 Hz, 30 µs in the ±half window, 40 µs to a sixteenth); a 1 kHz frame's stamp is
    every eighth sixteenth at 500 Hz, and a frame on a step's sixteenth took half of either
    side. The spread is the σ the χ²'s fall about the top gives, at most the sixteenths'.
    A step with fewer than :data:`MIN_HALF` samples either side there keeps its own; so
    does every step not in ``only``. Unless ``near`` (the instants known to a sixteenth),
    each is first looked for within a sample, in quarters and sixteenths."""
    n = x.shape[0]
    w = REACH * half
    c = _nearest(where)
    tau = np.arange(-w, w + 1)
    pos = c[:, None] + tau[None, :]  # (k, r)
    prev = np.concatenate(([-np.inf], where[:-1]))
    nxt = np.concatenate((where[1:], [np.inf]))
    mask = (pos > prev[:, None] + _APART) & (pos < nxt[:, None] - _APART)
    mask &= (pos >= 0) & (pos < n)
    frac = where - c
    left = (mask & (tau[None, :] < frac[:, None])).sum(axis=1)
    right = (mask & (tau[None, :] > frac[:, None])).sum(axis=1)
    ok = (left >= MIN_HALF) & (right >= MIN_HALF)
    if only is not None:
        ok &= only
    out_at, out_sd = where.copy(), spread.copy()
    stages: tuple[float, ...] = (1.0 / (4 * SUBSTEPS), 1.0 / (_FINE * SUBSTEPS))
    if not near:
        stages = (0.25, 1.0 / SUBSTEPS, *stages)
    scale = 1.0 / np.sqrt(s2)
    u = tau / w
    for lo in range(0, len(where), 512):  # (a bounded block of steps at a time)
        sel = np.flatnonzero(ok[lo : lo + 512]) + lo
        if not len(sel):
            continue
        m = mask[sel].astype(np.float64)  # (k, r)
        p = np.clip(pos[sel], 0, n - 1)
        rows = (x[p] - x[c[sel]][:, None, :]) * scale[None, None, :] * m[:, :, None]  # (k, r, J)
        # everything from sums of uᵖ times the samples, their mask, over the window and past
        # each trial's step: the quadratic's normal equations (G, 3 × 3; its coefficients
        # ``beta``), and the step's column (u − d)₊² = u² − 2ud + d² past d against the
        # samples, the quadratic and itself. The trials' steps are within 0.6 of a sample
        # of the centre: the first sample past each is one of the four from the centre's
        # left neighbour on
        first, count = w - 1, 4
        up = u[None, :] ** np.arange(5)[:, None]  # (5, r)
        mom = up @ m.T  # (5, k): Σ m uᵖ
        gram = np.stack([mom[i : i + 3].T for i in range(3)], axis=1)  # (k, 3, 3)
        inv = np.linalg.inv(gram)
        beta = inv @ (up[:3] @ rows)  # (k, 3, J)
        tail_x = _tail_sums(rows, u, 3, first, count)  # (3, k, count, J)
        tail_m = _tail_sums(m[:, :, None], u, 5, first, count)[..., 0]  # (5, k, count)
        at, sd = frac[sel], out_sd[sel]
        k = np.arange(len(sel))[:, None]
        for h in stages:  # coarse, then fine
            trial = np.arange(-4, 5) * h  # (D,)
            d = (at[:, None] + trial[None, :]) / w  # (k, D)
            past = np.clip(np.floor(d * w).astype(np.int64) + w + 1 - first, 0, count - 1)
            tm = tail_m[:, k, past]  # (5, k, D)
            col_q = np.stack(
                [tm[i + 2] - 2 * d * tm[i + 1] + d**2 * tm[i] for i in range(3)], axis=2
            )  # (k, D, 3): the column against 1, u, u²
            dd = d[..., None]
            tx = tail_x[:, k, past]  # (3, k, D, J)
            proj = tx[2] - 2 * dd * tx[1] + dd**2 * tx[0] - col_q @ beta  # (k, D, J)
            norm = tm[4] - 4 * d * tm[3] + 6 * d**2 * tm[2] - 4 * d**3 * tm[1] + d**4 * tm[0]
            norm -= np.einsum("kdp,kpq,kdq->kd", col_q, inv, col_q)
            score = (proj * proj).sum(axis=2) / np.maximum(norm, 1e-300)  # (k, D)
            i = np.clip(np.argmax(score, axis=1), 1, len(trial) - 2)
            a, b, e = (score[k[:, 0], i + o] for o in (-1, 0, 1))
            curve = a - 2.0 * b + e  # = −2 h² / σ² about the top
            peak = curve < 0
            shift = np.where(peak, 0.5 * (a - e) / np.where(peak, curve, -1.0), 0.0)
            at = np.clip(at + trial[i] + h * np.clip(shift, -1.0, 1.0), -1.5, 1.5)
        out_at[sel] = c[sel] + at
        sd = np.where(peak, h * np.sqrt(2.0 / np.maximum(-curve, 1e-300)), sd)
        out_sd[sel] = np.minimum(sd, out_sd[sel])
    return out_at, out_sd


#: the most rounds of :func:`_missed_steps` (two steps missed between two found: a move's
#: cruise steps, where its ramps' were found)
SPLIT_ROUNDS = 3


def _powers(u: F64, top: int) -> list[F64]:
    """``u⁰ … u^top`` by products (a float power costs ten of them)."""
    out = [np.ones_like(u), u]
    for _ in range(top - 1):
        out.append(out[-1] * u)
    return out[: top + 1]


def _piece_rows(first: I64, last: I64) -> tuple[I64, I64, I64, F64, F64]:
    """The samples of the pieces ``[first, last]`` (k,) laid end to end: where each
    piece's rows start (k,), each row's piece (m,) and sample (m,), its time within its
    piece ``u`` in [−1, 1] (m,), and the pieces' half-lengths in samples (k,)."""
    count = last - first + 1
    starts = np.cumsum(count) - count
    piece = np.repeat(np.arange(len(first)), count)
    idx = first[piece] + (np.arange(count.sum()) - starts[piece])
    mid = 0.5 * (first + last)
    scale = np.maximum(0.5 * (last - first), 1.0)
    u = (idx - mid[piece]) / scale[piece]
    return starts, piece, idx, u, scale


def _piece_quadratics(u: F64, y: F64, starts: I64, piece: I64) -> tuple[F64, F64]:
    """One least-squares quadratic in ``u`` per piece through the rows ``y`` (m, C) of
    :func:`_piece_rows`: each row's coefficients (m, 3, C) and residual (m, C)."""
    up = _powers(u, 4)
    mom = np.stack([np.add.reduceat(v, starts) for v in up])  # (5, k)
    rhs = np.stack([np.add.reduceat(up[p][:, None] * y, starts) for p in range(3)], 1)  # (k, 3, C)
    gram = np.stack([mom[i : i + 3].T for i in range(3)], axis=1)  # (k, 3, 3)
    c = np.linalg.solve(gram, rhs)[piece]  # (m, 3, C)
    res = y - (c[:, 0] + u[:, None] * (c[:, 1] + u[:, None] * c[:, 2]))
    return c, res


def _piece_chi2(x: F64, s2: F64, first: I64, last: I64) -> F64:
    """The χ² (k,) that one quadratic a joint leaves over each piece's samples ``[first,
    last]`` of ``x`` (n, J), pooled over the joints (noise ``s2`` (J,))."""
    starts, piece, idx, u, _ = _piece_rows(first, last)
    y = (x[idx] - x[first][piece]) / np.sqrt(s2)[None, :]  # (m, J)
    _, res = _piece_quadratics(u, y, starts, piece)
    out: F64 = np.add.reduceat((res * res).sum(axis=1), starts)
    return out


def _best_split(y: F64) -> tuple[float, float]:
    """For one piece's samples ``y`` (m, J) (noise units), the instant (samples from its
    first, between two samples, to a sixteenth) where a quadratic joined to another
    (position and velocity continuous) explains the most beyond one quadratic, with at
    least :data:`MIN_HALF` samples either side; and what it explains (χ²)."""
    m = len(y)
    t = np.arange(m, dtype=np.float64)
    scale = max(0.5 * (m - 1), 1.0)
    u = (t - 0.5 * (m - 1)) / scale
    basis = u[None, :] ** np.arange(3)[:, None]  # (3, m)
    inv = np.linalg.inv(basis @ basis.T)
    beta = inv @ (basis @ y)  # (3, J)

    def explained(d: F64) -> F64:  # d (D,): the joins, samples from the first
        col = np.clip(u[None, :] - ((d - 0.5 * (m - 1)) / scale)[:, None], 0.0, None) ** 2
        cb = col @ basis.T  # (D, 3)
        proj = col @ y - cb @ beta  # (D, J)
        norm = (col * col).sum(axis=1) - np.einsum("dp,pq,dq->d", cb, inv, cb)
        out: F64 = (proj * proj).sum(axis=1) / np.maximum(norm, 1e-300)
        return out

    coarse = np.arange(MIN_HALF - 0.5, m - MIN_HALF, 1.0)
    if not len(coarse):
        return 0.0, 0.0
    e = explained(coarse)
    top = coarse[int(np.argmax(e))]
    fine = top + np.arange(-SUBSTEPS, SUBSTEPS + 1) / SUBSTEPS
    fine = fine[(fine > MIN_HALF - 1) & (fine < m - MIN_HALF)]
    ef = explained(fine)
    i = int(np.argmax(ef))
    return float(fine[i]), float(ef[i])


def _insert(
    x: F64, s2: F64, where: F64, spread: F64, new: F64, half: int
) -> tuple[F64, F64, NDArray[np.bool_], NDArray[np.intp]]:
    """The steps ``where`` (their ``spread``) with the steps ``new``, these and their
    neighbours placed anew (:func:`_refine`, from a sample away); returns the steps, their
    spreads, which are new, and the order that merged them."""
    grown = np.concatenate((where, new))
    order = np.argsort(grown, kind="stable")
    is_new = np.concatenate((np.zeros(len(where), bool), np.ones(len(new), bool)))[order]
    at, sd = grown[order], np.concatenate((spread, np.full(len(new), 0.5)))[order]
    redo = is_new | np.roll(is_new, 1) | np.roll(is_new, -1)
    at, sd = _refine(x, s2, at, sd, half, redo, near=False)
    return at, sd, is_new, order


def _white(x: F64, s2: F64, where: F64, a: I64, b: I64) -> NDArray[np.bool_]:
    """Whether one quadratic a joint leaves no more than white noise would (pooled, within
    :data:`PIECE_Z` σ of the χ²) over the samples strictly between the steps ``where[a]``
    and ``where[b]`` (k,) each; so where there are too few samples to tell."""
    n, nj = x.shape
    first = np.clip(np.floor(where[a]).astype(np.int64) + 1, 0, n - 1)
    last = np.clip(np.ceil(where[b]).astype(np.int64) - 1, 0, n - 1)
    count = last - first + 1
    out = count < MIN_HALF
    sel = np.flatnonzero(~out)
    if len(sel):
        dof = nj * (count[sel] - 3.0)
        chi2 = _piece_chi2(x, s2, first[sel], last[sel])
        out[sel] = chi2 - dof <= PIECE_Z * np.sqrt(2.0 * dof)
    return out


def _missed_steps(
    x: F64, s2: F64, where: F64, spread: F64, joint_ok: NDArray[np.bool_], half: int
) -> tuple[F64, F64, NDArray[np.bool_], F64]:
    """The steps ``where`` (ascending, refined; their ``spread`` and the joints that take
    each, ``joint_ok`` (J, k)) with the steps the search missed: between two steps the
    motion is one quadratic, so a piece between two (at most :data:`PIECE_MAX`
    half-windows) whose one quadratic a joint leaves more than white noise would (pooled,
    :data:`PIECE_Z` σ over its χ²) holds another step, where a quadratic joined to another
    explains the most, when that is beyond χ²_J at :data:`P_FALSE` by :data:`MARGIN`; kept
    where, with it and its neighbours placed as :func:`_refine` places them, both pieces
    beside it are white noise (:func:`_white`); every joint takes a new step. A move's
    short dwell (0.1 s: its stop and the next start 8 samples apart at 79 Hz), both of its
    cruise steps, or a step taken for a kink were missed one time in 30. Returns the
    steps, their spreads, the joints that take them, and the new steps alone."""
    n, nj = x.shape
    sure = chi2_quantile(nj, P_FALSE) + MARGIN
    added = np.zeros(len(where), bool)
    fresh = np.ones(len(where), bool)  # the steps whose pieces are still to be judged
    for _ in range(SPLIT_ROUNDS):
        if len(where) < 2:
            break
        first = np.floor(where[:-1]).astype(np.int64) + 1
        last = np.ceil(where[1:]).astype(np.int64) - 1
        count = last - first + 1
        keep = (count >= 2 * MIN_HALF + 1) & (where[1:] - where[:-1] <= PIECE_MAX * half)
        keep &= (first >= 0) & (last < n) & (fresh[:-1] | fresh[1:])
        pieces = np.flatnonzero(keep)
        if not len(pieces):
            break
        bad = ~_white(x, s2, where, pieces, pieces + 1)
        new = []
        for p in pieces[bad].tolist():
            f, la = int(first[p]), int(last[p])
            at, by = _best_split((x[f : la + 1] - x[f]) / np.sqrt(s2)[None, :])
            if by > sure:
                new.append(f + at)
        if not new:
            break
        # placed, with their neighbours; kept where both pieces beside are then white noise
        # (the misfit of a neighbour placed off is no step)
        tried = _insert(x, s2, where, spread, np.array(new), half)
        pos = np.flatnonzero(tried[2])
        good = _white(x, s2, tried[0], pos - 1, pos) & _white(x, s2, tried[0], pos, pos + 1)
        if not good.any():
            break
        if not good.all():
            tried = _insert(x, s2, where, spread, np.array(new)[good], half)
        where, spread, is_new, order = tried
        joint_ok = np.concatenate((joint_ok, np.ones((nj, int(is_new.sum())), bool)), 1)[:, order]
        added = np.concatenate((added, np.ones(int(is_new.sum()), bool)))[order]
        fresh = is_new
    return where, spread, joint_ok, where[added]


def _tail_sums(v: F64, u: F64, powers: int, first: int, count: int) -> F64:
    """For ``v`` (k, r, C) and the window's times ``u`` (r,): the sums from each of the
    samples ``first … first + count − 1`` on, ``Σ_{s ≥ i} u_sᵖ v_s`` for p < ``powers``
    (powers, k, count, C)."""
    up = u[None, :] ** np.arange(powers)[:, None]  # (powers, r)
    out = np.empty((powers, v.shape[0], count, v.shape[2]))
    out[:, :, -1] = np.swapaxes(up[:, first + count - 1 :] @ v[:, first + count - 1 :], 0, 1)
    for j in range(count - 2, -1, -1):  # (the few samples by the centre, added one at a time)
        out[:, :, j] = out[:, :, j + 1] + up[:, first + j, None, None] * v[None, :, first + j]
    return out


def _centred_step(x: F64, s2: F64, h: int) -> Callable[[NDArray[np.intp]], F64]:
    """What a step at the centre of each ±``h`` window explains beyond a cubic, pooled over
    the joints ``x`` in noise units (:func:`_pooled`), for the windows centred on (…)."""
    one = _junction(h, 3, _STEP, (0.0,))[1]
    return lambda c: _pooled(x, s2, c, h, one)[0][..., 0]


def _short(half: int) -> int:
    """The windows half as long, for steps nearer each other than ``half``."""
    return max(MIN_HALF, half // 2)


def _close_steps(x: F64, s2: F64, at: I64, half: int) -> tuple[I64, NDArray[np.bool_]]:
    """Steps that the ±``half`` windows about the candidates ``at`` (grid samples) took for
    one smooth junction: the two strongest peaks of a centred step's evidence in windows
    half as long, about each candidate; a pair where a quadratic joined at both (position
    and velocity continuous) explains the window about them beyond a cubic joined to a
    smooth junction (jerk and snap free) by :data:`MARGIN`: a short cruise's. Returns
    those steps (samples) and which candidates had them."""
    n, nj = x.shape
    h = _short(half)
    paired = np.zeros(len(at), bool)
    if not len(at) or h >= half:
        return np.zeros(0, np.int64), paired
    score = _centred_step(x, s2, h)
    pos = np.clip(at[:, None] + np.arange(-half, half + 1)[None, :], h, n - h - 1)
    got = score(pos)
    got = np.where(got > chi2_quantile(nj, P_FALSE), got, 0.0)
    reach = h // 2
    pad = np.pad(got, ((0, 0), (reach, reach)))
    best = np.max(np.stack([pad[:, i : i + got.shape[1]] for i in range(2 * reach + 1)]), axis=0)
    found: list[I64] = []
    for i in range(len(at)):  # a loop over the short cruises, a few a minute
        cols = np.flatnonzero((got[i] > 0) & (got[i] >= best[i]))
        if len(cols) < 2:
            continue
        two = np.sort(pos[i, cols[np.argsort(-got[i, cols], kind="stable")[:2]]])
        if two[1] - two[0] > reach and _two_steps(x, s2, two, half):
            paired[i] = True
            found.append(two)
    out = np.concatenate(found) if found else np.zeros(0, np.int64)
    return out, paired


def _paired_with(x: F64, s2: F64, cand: I64, steps: I64, taken: I64, half: int) -> I64:
    """Of the peaks ``cand`` (grid samples) within two windows of one of ``steps``: those
    that, climbed in the windows half as long, pass for a step there, with every candidate
    ``taken`` outside that window, and make two steps with the nearest of ``steps``
    (:func:`_two_steps`)."""
    if not len(cand) or not len(steps):
        return np.zeros(0, np.int64)
    n, nj = x.shape
    h = _short(half)
    s_at = np.sort(steps)
    cand = cand[distance(n, s_at.astype(np.float64))[cand] <= 2 * half]
    # a step of its own in the short windows, where one a step's skirt raised has nothing
    score = _centred_step(x, s2, h)
    others = np.sort(taken).astype(np.float64)
    thr = chi2_quantile(nj, P_FALSE)
    for climbed in (False, True):  # (the cheap tests first: most are a step's sidelobes)
        cand = cand[distance(n, others)[cand] > h]
        if climbed:
            cand = _climb(score, cand, h, h // 2, n)
        cand = cand[score(cand) > thr]
    keep = distance(n, others)[cand] > h
    out = []
    for c in np.unique(cand[keep]):  # a loop over the peaks by a step, a few a minute
        j = int(np.searchsorted(s_at, c))
        other = min((s_at[k] for k in (j - 1, j) if 0 <= k < len(s_at)), key=lambda v: abs(v - c))
        if _two_steps(x, s2, np.sort(np.array([c, other])), half):
            out.append(int(c))
    return np.array(out, np.int64)


def _two_steps(x: F64, s2: F64, two: I64, half: int) -> bool:
    """Whether, in the window about the samples ``two`` (2,) (±``half``, or more to hold both
    with half a short window beyond), a quadratic joined at both (position and velocity
    continuous, the acceleration free at each) explains the joints ``x`` beyond a cubic
    joined to a smooth junction (jerk and snap free) anywhere between them by
    :data:`MARGIN` (noise units): two steps, not one smooth junction."""
    n = x.shape[0]
    mid = (int(two[0]) + int(two[1])) // 2
    w = max(half, (int(two[1]) - int(two[0])) // 2 + _short(half))
    if mid - w < 0 or mid + w >= n:
        return False
    rows = (x[mid - w : mid + w + 1] - x[mid]) / np.sqrt(s2)[None, :]
    tau = np.arange(-w, w + 1) / w
    knots = (two - mid) / w
    # what a quadratic leaves, less what each step's column explains of it (orthogonal to
    # the quadratic; the second's made orthogonal to the first's too, for both together)
    qq = _poly_basis(w, 2)
    left_q = rows - qq @ (qq.T @ rows)  # (r, J)
    ramps = np.clip(tau[:, None] - knots[None, :], 0.0, None) ** 2
    ramps -= qq @ (qq.T @ ramps)
    unit = ramps / np.linalg.norm(ramps, axis=0)
    second = ramps[:, 1] - unit[:, 0] * (unit[:, 0] @ ramps[:, 1])
    second /= np.linalg.norm(second)
    rss_q = float(np.sum(left_q * left_q))
    by_one = ((unit.T @ left_q) ** 2).sum(axis=1)  # (2,): each step alone
    by_steps = rss_q - float(by_one[0]) - float(((second @ left_q) ** 2).sum())
    # each step needed: the other alone leaves more than noise would (a sidelobe paired
    # with a step adds nothing to it)
    alone = rss_q - float(by_one.max())
    if alone - by_steps < chi2_quantile(x.shape[1], P_FALSE):
        return False
    # a cubic joined to a smooth junction at each sample between them: what the cubic
    # leaves, less what the junction's two columns explain of it (made orthonormal and
    # orthogonal to the cubic, every junction at once)
    qc = _poly_basis(w, 3)
    left = rows - qc @ (qc.T @ rows)  # (r, J)
    d = np.arange(int(two[0]) - mid, int(two[1]) - mid + 1) / w
    cols = np.clip(tau[None, :, None] - d[:, None, None], 0.0, None) ** _SMOOTH_P  # (D, r, 2)
    cols -= qc @ (qc.T @ cols)
    a, b = cols[:, :, 0], cols[:, :, 1]
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b -= a * np.einsum("dr,dr->d", a, b)[:, None]
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    by_smooth = float(np.sum(left * left)) - ((a @ left) ** 2 + (b @ left) ** 2).sum(axis=1)
    return float(by_smooth.min()) > by_steps + MARGIN


@lru_cache(maxsize=64)
def _poly_basis(w: int, degree: int) -> F64:
    """The polynomials of ``degree`` over the ±``w`` window as an orthonormal basis
    (2w + 1, degree + 1), by QR. Read-only, cached."""
    tau = np.arange(-w, w + 1) / w
    q: F64 = np.linalg.qr(np.stack([tau**j for j in range(degree + 1)], axis=1))[0]
    q.setflags(write=False)
    return q


def _peaks(cand: I64, g: F64, reach: int) -> I64:
    """The candidates ``cand`` where ``g`` (zero elsewhere) is highest within ``reach``
    samples, the first of a flat top's twins."""
    around = -running_min(-g, 2 * reach + 1)  # (the sliding maximum: g is never negative)
    peaks: I64 = cand[g[cand] >= around[cand]]
    if len(peaks) > 1:
        peaks = peaks[np.concatenate(([True], np.diff(peaks) > reach))]
    return peaks


def _climb(score: Callable[[NDArray[np.intp]], F64], at: I64, half: int, reach: int, n: int) -> I64:
    """Each of ``at`` (samples) moved, ``reach`` samples at a time at most, to the local
    maximum of ``score`` (the pooled evidence of the window of ±``half`` centred on each
    sample it is given); kept ``half`` from the ends. Each centre's
    score is computed once (the candidates' reaches overlap, and so do a climb's steps)."""
    at = np.clip(at, half, n - half - 1)
    offs = np.arange(-reach, reach + 1)
    value = np.full(n, np.nan)  # each centre's score, once scored
    for _ in range(8):
        cand = np.clip(at[:, None] + offs[None, :], half, n - half - 1)
        new = np.unique(cand[np.isnan(value[cand])])
        if len(new):
            value[new] = score(new)
        got = value[cand]
        moved = cand[np.arange(len(at)), np.argmax(got, axis=1)]
        if (moved == at).all():
            break
        at = moved
    out: I64 = at
    return out


def _apart(at: F64, strength: F64, gap: int) -> F64:
    """Of the positions ``at`` (k,), those no stronger one lies within ``gap`` samples of
    (two candidates climbed onto one kink, or near it), ascending."""
    kept: list[float] = []  # ascending
    for i in np.argsort(-strength, kind="stable"):  # a loop over kinks, a few a minute
        a = float(at[i])
        j = bisect.bisect_left(kept, a)  # the nearest kept ones are either side of it
        if all(abs(a - kept[m]) >= gap for m in (j - 1, j) if 0 <= m < len(kept)):
            kept.insert(j, a)
    return np.array(kept, np.float64)


#: the most window samples (candidates × window × joints) gathered at once
_GATHER = 1 << 21


def _by_joint(x: F64, s2: F64, at: NDArray[np.intp], w: int, *bases: F64) -> list[F64]:
    """For the joints ``x`` (n, J) with noise variances ``s2`` (J,), in the windows of
    ±``w`` samples centred on ``at`` (…): how much each of ``bases`` (D, 2w + 1, K)
    explains, in noise units, per joint (…, J, D) each. Each basis is orthonormal and
    orthogonal to the polynomials of its window (:func:`_junction`), so what it explains of
    a window is what it explains beyond them: the squared norm of the window's projection
    on it, by one matrix product (BLAS) over every joint and basis at once, a bounded block
    of windows at a time."""
    r = 2 * w + 1
    nj = x.shape[1]
    flat_at = np.asarray(at).reshape(-1)
    k = len(flat_at)
    mats = [b.transpose(1, 0, 2).reshape(r, -1) for b in bases]
    got = [np.empty((k, nj, b.shape[0])) for b in bases]
    view = sliding_window_view(x, r, axis=0)  # (n − 2w, J, r): the window from each sample
    step = max(1, _GATHER // max(1, r * nj))
    for s in range(0, k, step):
        rows = view[flat_at[s : s + step] - w]  # (k, J, r)
        rows -= rows[:, :, w : w + 1]  # less the centre: the same in a block as in the whole
        flat = rows.reshape(-1, r)
        for g, m, b in zip(got, mats, bases, strict=True):
            prod = flat @ m
            np.square(prod, out=prod)
            g[s : s + step] = prod.reshape(-1, nj, b.shape[0], b.shape[2]).sum(axis=3)
    shape = np.shape(at)
    return [(g / s2[None, :, None]).reshape((*shape, nj, g.shape[2])) for g in got]


def _pooled(x: F64, s2: F64, at: NDArray[np.intp], w: int, *bases: F64) -> list[F64]:
    """:func:`_by_joint`, summed over the joints (…, D) each."""
    return [g.sum(axis=-2) for g in _by_joint(x, s2, at, w, *bases)]


def _is_step(v: _Verdict, least: float) -> NDArray[np.bool_]:
    """Where the wide window says step: the free acceleration lowers the residual beyond
    ``least`` (noise units) and by :data:`STEP_SHARE` of what the junction explains."""
    out: NDArray[np.bool_] = (v.step_by > least) & (v.step_by > STEP_SHARE * v.kink_by)
    return out


class _Verdict(NamedTuple):
    """The wide window's verdict on each candidate (k,)."""

    inside: NDArray[np.bool_]  # the wide window fits in the segment (else no verdict)
    step_by: F64  # how much more a free acceleration lowers the residual than a kink alone
    step_at: I64  # where the step would be, samples
    kink_by: F64  # how much a kink lowers the residual of a quintic through the window
    kink_at: F64  # where the kink would be, grid positions (to a sixteenth)

    def take(self, sel: NDArray[np.intp] | NDArray[np.bool_]) -> _Verdict:
        """The verdicts on the candidates ``sel``."""
        return _Verdict(
            self.inside[sel],
            self.step_by[sel],
            self.step_at[sel],
            self.kink_by[sel],
            self.kink_at[sel],
        )


def _wide_look(
    x: F64,
    s2: F64,
    at: I64,
    half: int,
    climb: bool,
    steps: I64 | None = None,
    prior: _Verdict | None = None,
) -> _Verdict:
    """For each candidate ``at`` (grid samples): the wide window's verdict (see
    :func:`find_junctions`). With ``climb``, each is first moved to where a junction at the
    centre of the wide window explains the most; then, in the window centred there, the
    best kink and the best step over the offsets within half a short window of it.

    ``steps`` (samples): the short window's steps. A candidate's window stops short of every
    other one (a short move's cruise, 0.17 s between its two steps, put both inside each
    other's ±0.2 s window, where a quintic and one junction explain neither: both passed for
    kinks, 20 ms off), down to the short window's ``half``.

    ``prior``: the verdicts without the climb on these same candidates (and ``steps``),
    taken as they are where the climb stays put (the same window: the same verdict)."""
    wide = KINK_WIDTH * half
    k = len(at)
    out = _Verdict(np.zeros(k, bool), np.zeros(k), at.copy(), np.zeros(k), at.astype(np.float64))
    widths = _room(at, np.zeros(0, np.int64) if steps is None else steps, half, wide)
    for w in np.unique(widths):
        mine = np.flatnonzero(widths == w)
        before = None if prior is None else prior.take(mine)
        got = _look_in(x, s2, at[mine], half, int(w), climb, before)
        for column, value in zip(out, got, strict=True):
            column[mine] = value
    return out


def _room(at: I64, steps: I64, half: int, wide: int) -> I64:
    """The wide window's half-width (samples) for each candidate ``at``: ``wide``, less
    what reaches the nearest of ``steps`` farther than half a short window from it (nearer,
    it is the candidate's own), at least ``half``."""
    far = np.full(len(at), wide, np.int64)
    if not len(steps) or not len(at):
        return far
    gap = np.abs(at[:, None] - np.sort(steps)[None, :])
    gap = np.where(gap > half // 2, gap, np.iinfo(np.int64).max // 4).min(axis=1)
    out: I64 = np.clip(np.minimum(far, gap - 1), half, wide)
    return out


def _look_in(
    x: F64, s2: F64, at: I64, half: int, wide: int, climb: bool, prior: _Verdict | None = None
) -> _Verdict:
    """:func:`_wide_look` for candidates that all take the half-width ``wide``."""
    n = x.shape[0]
    lo, hi = wide + wide // 2, n - wide - wide // 2
    inside = (at >= lo) & (at < hi)
    offs = _near(half)  # the offsets within half a short window
    c2 = _junction(wide, 5, _KINK, offs)[1]
    c1 = _junction(wide, 5, _KINK_STEP, offs)[1]
    offs_n = np.asarray(offs, np.int64)
    k = len(at)
    out = _Verdict(inside, np.zeros(k), at.copy(), np.zeros(k), at.astype(np.float64))
    pos = at[inside]
    if not len(pos):
        return out

    if climb:
        centred = _junction(wide, 5, _KINK, (0.0,))[1]
        pos = _climb(lambda c: _pooled(x, s2, c, wide, centred)[0][..., 0], pos, wide, half // 2, n)
        pos = np.clip(pos, lo, hi - 1)
    if prior is not None:  # where the climb stayed, the window's verdict is the prior's
        stay = (pos == at[inside]) & prior.inside[inside]
        if stay.any():
            fresh = _look_in(x, s2, pos[~stay], half, wide, False)
            for column, old, new in zip(out, prior, fresh, strict=True):
                if column is not out.inside:
                    column[np.flatnonzero(inside)[stay]] = old[inside][stay]
                    column[np.flatnonzero(inside)[~stay]] = new
            return out
    kink, step = _pooled(x, s2, pos, wide, c2, c1)
    rows_at = np.arange(len(pos))
    bk, bs = np.argmax(kink, axis=1), np.argmax(step, axis=1)
    out.step_by[inside] = step[rows_at, bs] - kink[rows_at, bk]
    out.step_at[inside] = pos + offs_n[bs]
    out.kink_by[inside] = kink[rows_at, bk]
    kink_at = np.clip(pos + offs_n[bk], lo, hi - 1)
    # to a sixteenth of a sample: a junction at that instant, in the window centred on it
    frac = _junction(wide, 5, _KINK, _SIXTEENTHS)[1]
    out.kink_at[inside] = kink_at + _sixteenth(_pooled(x, s2, kink_at, wide, frac)[0])
    return out


def _nearest(at: F64) -> I64:
    """The sample nearest each grid position, halves up (``np.round``'s halves to even
    would put a kink at 521.5 of a block on 522 and at 3002.5 of the whole on 3002)."""
    out: I64 = np.floor(np.asarray(at) + 0.5).astype(np.int64)
    return out


def distance(n: int, at: F64) -> I64:
    """Samples from each of ``n`` samples to the nearest of the steps ``at`` (ascending,
    grid positions); a distance beyond any window where there is none."""
    if not len(at):
        return np.full(n, np.iinfo(np.int64).max // 4, np.int64)
    steps = _nearest(at)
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


def _taps(half: int, offsets: F64, deriv: int, period_s: float) -> F64:
    """Taps (k, 2·half + 1) giving the ``deriv``-th derivative at the centre of the
    least-squares polynomial of :data:`FIT_ORDER` with a step ``(τ − τⱼ)₊²`` at each of the
    offsets (k, m) (samples from the centre, between the samples, inside the window); a step beyond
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
    gram = np.swapaxes(wc, 1, 2) @ cols  # (k, c, c)
    gram[:, np.arange(p, p + m), np.arange(p, p + m)] += far  # (a dropped column: inert)
    try:
        z = np.linalg.solve(gram, row[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:  # two steps by the window's edge leave a column no sample
        z = (np.linalg.pinv(gram, hermitian=True) @ row[:, :, None])[:, :, 0]
    out: F64 = (wc @ z[:, :, None])[:, :, 0] / (half * period_s) ** deriv
    return out


def fit_across(
    x: F64,
    at: F64,
    half: int,
    reach: int,
    period_s: float,
    acc: F64,
    vel: F64 | None,
    skip: NDArray[np.bool_] | None = None,
) -> None:
    """Overwrite ``acc`` (and ``vel``) of ``x`` (n,) within ``reach`` samples of a step
    with the fits across the steps ``at`` (grid positions: each joined at its own instant,
    to a :data:`FIT_PARTS` th of a sample; which windows hold it, by its nearest sample;
    see the module's text); the rare sample whose window holds three steps or more keeps
    its value, and so does every sample in ``skip`` (n,). (Joined at the nearest sample
    instead, a step half a sample off bent the pieces beside it: 0.01–0.05 rad/s² within
    20 ms of a move's step.)"""
    n = len(x)
    if not len(at):
        return
    steps = _nearest(at)
    near = distance(n, at) <= reach
    near[:half], near[n - half :] = False, False
    if skip is not None:
        near &= ~skip
    idx = np.flatnonzero(near)
    # the steps strictly inside each sample's window (one at its very edge adds nothing)
    lo = np.searchsorted(steps, idx - half + 1)
    hi = np.searchsorted(steps, idx + half - 1, side="right")
    count = hi - lo
    for m in (0, 1, 2):
        sel = count == m
        if not sel.any():
            continue
        mid = idx[sel]
        if m:  # each step at its own instant (to a 64th of a sample), from each sample
            offs = np.stack([at[lo[sel] + j] - mid for j in range(m)], axis=1)
            codes = np.rint(offs * FIT_PARTS).astype(np.int64)
        else:  # no step inside the window: the plain quadratic
            codes = np.zeros((len(mid), 0), np.int64)
        # the distinct offsets, by one integer each
        code = (codes + half * FIT_PARTS) @ (2 * half * FIT_PARTS + 1) ** np.arange(m - 1, -1, -1)
        keys, inv = np.unique(code, return_inverse=True)
        inv = inv.reshape(-1)
        ka = _step_taps(half, m, keys, 2, period_s)
        kv = _step_taps(half, m, keys, 1, period_s) if vel is not None else None
        _apply_taps(x, mid, inv, half, ka, kv, acc, vel)


#: the steps' instants in the fits across them, in parts of a sample: a step's own
#: instant is known to 0.01 sample (:func:`_refine`); its taps for each of the 64 parts of
#: each sample are computed once (:data:`_STEP_TAPS`)
FIT_PARTS = 64
#: the fits' taps computed so far, by (half-width, steps in the window, derivative): the
#: offsets' codes (ascending, one integer for the m offsets in :data:`FIT_PARTS`) and their
#: taps, unscaled (every joint's steps and every block's take the same ones)
_STEP_TAPS: dict[tuple[int, int, int], tuple[I64, F64]] = {}


def _step_taps(half: int, m: int, code: I64, deriv: int, period_s: float) -> F64:
    """:func:`_taps` (k, 2·half + 1) for the ``m`` steps' offsets coded ``code`` (k,
    ascending: samples from the centre times :data:`FIT_PARTS`, plus ``half ·
    FIT_PARTS``, the digits of one integer in base ``2 · half · FIT_PARTS + 1``), each
    computed once (:data:`_STEP_TAPS`)."""
    known, taps = _STEP_TAPS.get(
        (half, m, deriv), (np.zeros(0, np.int64), np.zeros((0, 2 * half + 1)))
    )
    at = np.minimum(np.searchsorted(known, code), max(len(known) - 1, 0))
    new = code if not len(known) else code[known[at] != code]
    if len(new):
        if len(known) + len(new) > _KINK_TAPS_MAX:  # full: kept are this call's alone
            known, taps = np.zeros(0, np.int64), np.zeros((0, 2 * half + 1))
            new = code
        base = 2 * half * FIT_PARTS + 1
        digits = (new[:, None] // base ** np.arange(m - 1, -1, -1)[None, :]) % base  # (k, m)
        offs = (digits - half * FIT_PARTS) / FIT_PARTS
        got = [_taps(half, offs[k0 : k0 + 4096], deriv, 1.0) for k0 in range(0, len(new), 4096)]
        known = np.concatenate((known, new))
        order = np.argsort(known, kind="stable")
        known, taps = known[order], np.concatenate((taps, *got))[order]
        _STEP_TAPS[(half, m, deriv)] = (known, taps)
        at = np.searchsorted(known, code)
    out: F64 = taps[at] / period_s**deriv
    return out


#: an offset from the junctions this many samples share is applied by its taps alone
_SHARED = 16


def _apply_taps(
    x: F64,
    at: I64,
    inv: NDArray[np.intp],
    w: int,
    ka: F64,
    kv: F64 | None,
    acc: F64,
    vel: F64 | None,
) -> None:
    """``acc[at]`` (and ``vel[at]``): the taps ``ka[inv]`` (``kv[inv]``; (K, 2w + 1) each)
    applied to the ±``w`` windows of ``x`` (n,) about each of ``at`` (k,), less each
    window's centre sample (the taps ignore a constant). The samples that share a row of
    taps with many others take it by itself, the rest each their own copy."""
    view = sliding_window_view(x, 2 * w + 1)  # (the window from each sample)
    many = np.bincount(inv, minlength=len(ka))[inv] >= _SHARED
    by_key = at[many][np.argsort(inv[many], kind="stable")]
    counts = np.bincount(inv[many], minlength=len(ka))
    starts = np.cumsum(counts) - counts
    for key in np.flatnonzero(counts):  # a loop over offsets (at most a few thousand)
        samples = by_key[starts[key] : starts[key] + counts[key]]
        for chunk in range(0, len(samples), 4096):
            part = samples[chunk : chunk + 4096]
            rows = view[part - w]  # (x[part + (−w … w)], row by row)
            rows -= rows[:, w : w + 1]
            acc[part] = np.einsum("ij,j->i", rows, ka[key])
            if vel is not None and kv is not None:
                vel[part] = np.einsum("ij,j->i", rows, kv[key])
    few, inv_few = at[~many], inv[~many]
    for chunk in range(0, len(few), 4096):
        part, keys = few[chunk : chunk + 4096], inv_few[chunk : chunk + 4096]
        rows = view[part - w]
        rows -= rows[:, w : w + 1]
        acc[part] = np.einsum("ij,ij->i", rows, ka[keys])
        if vel is not None and kv is not None:
            vel[part] = np.einsum("ij,ij->i", rows, kv[keys])


#: the kinks' taps computed so far, by (half-width, derivative, offset): unscaled (the
#: offsets are sixteenths of a sample, so a few thousand at a rate; every joint's kinks and
#: every block's take the same ones)
_KINK_TAPS: dict[tuple[int, int, float], F64] = {}
#: the most taps kept (then the table starts afresh)
_KINK_TAPS_MAX = 1 << 14


def _kink_taps(wide: int, offsets: F64, deriv: int, period_s: float) -> F64:
    """Taps (k, 2·wide + 1) giving the ``deriv``-th derivative at the centre of the
    least-squares quintic through the ±``wide`` window joined at each offset (k,) (samples
    from the centre) to another whose jerk may step there (``(τ − δ)₊³, ⁴, ⁵``); each
    offset's computed once (:data:`_KINK_TAPS`)."""
    offsets = np.asarray(offsets, np.float64)
    wanted = list(dict.fromkeys(offsets.tolist()))
    mine = {o: t for o in wanted if (t := _KINK_TAPS.get((wide, deriv, o))) is not None}
    missing = [o for o in wanted if o not in mine]
    if missing:
        got = _kink_taps_new(wide, np.array(missing), deriv)
        mine.update(zip(missing, got, strict=True))
        if len(_KINK_TAPS) + len(missing) > _KINK_TAPS_MAX:  # (this call's taps are its own)
            _KINK_TAPS.clear()
        _KINK_TAPS.update(((wide, deriv, o), t) for o, t in zip(missing, got, strict=True))
    out: F64 = np.stack([mine[o] for o in offsets.tolist()])
    out /= (wide * period_s) ** deriv
    return out


def _kink_taps_new(wide: int, offsets: F64, deriv: int) -> F64:
    """:func:`_kink_taps`' taps for ``offsets`` (k,), in units of the window (not yet
    divided by ``(wide · period)^deriv``)."""
    tau = np.arange(-wide, wide + 1) / wide
    d = offsets / wide
    k = len(d)
    cols = np.empty((k, len(tau), 9))
    for j in range(6):
        cols[:, :, j] = tau**j
    past = np.clip(-d, 0.0, None)  # a junction left of the centre acts on it
    row = np.zeros((k, 9))
    row[:, deriv] = math.factorial(deriv)
    for j, m in enumerate((3, 4, 5)):
        cols[:, :, 6 + j] = np.clip(tau[None, :] - d[:, None], 0.0, None) ** m
        row[:, 6 + j] = math.factorial(m) / math.factorial(m - deriv) * past ** (m - deriv)
    out: F64 = np.einsum("kc,kcr->kr", row, np.linalg.pinv(cols))
    return out


def fit_kinks(
    x: F64,
    kinks: F64,
    steps: F64,
    half: int,
    period_s: float,
    acc: F64,
    vel: F64 | None,
) -> None:
    """Overwrite ``acc`` (and ``vel``) of ``x`` (n,) within ``half`` samples of each kink
    (grid positions) with the derivatives of a quintic joined there to another whose jerk
    may step, fitted to the ±:data:`KINK_WIDTH` · ``half`` samples around each sample; not
    where one of the joint's ``steps`` falls in such a window (the step's fit holds)."""
    n = len(x)
    wide = KINK_WIDTH * half
    ks = _nearest(kinks)
    if len(steps):
        far = distance(n, steps)[np.clip(ks, 0, n - 1)] > 2 * wide
        ks, kinks = ks[far], kinks[far]
    if not len(ks):
        return
    idx = (ks[:, None] + np.arange(-half, half + 1)[None, :]).ravel()
    off = np.repeat(kinks, 2 * half + 1) - idx  # to the kink's own instant, in samples
    ok = (idx >= wide) & (idx < n - wide)
    idx, off = idx[ok], off[ok]
    keys, inv = np.unique(off, return_inverse=True)
    ka = _kink_taps(wide, keys, 2, period_s)
    kv = _kink_taps(wide, keys, 1, period_s) if vel is not None else None
    _apply_taps(x, idx, inv.ravel(), wide, ka, kv, acc, vel)


def side_of_step(
    t_frames: I64,
    acc_frames: F64,
    t_grid: F64,
    acc_grid: F64,
    at: F64,
    period: float,
    spread: F64 | None = None,
    vel_frames: F64 | None = None,
    vel_grid: F64 | None = None,
) -> None:
    """Frames ``t_frames`` (m,) whose accelerations ``acc_frames`` (m,) were interpolated
    between the two grid samples around a step ``at`` (grid positions; the grid
    ``t_grid`` (n,) with accelerations ``acc_grid`` (n,), ``period`` apart) take the side
    of the step they are on instead: the acceleration a sample before it, or after it.
    Interpolated, a 3 rad/s² step would be a spike of half of it on the frames between.
    With the steps' ``spread`` (σ of each instant, samples), a frame takes the two sides
    weighed by the chance that it is past the step: a frame 0.1 ms from a step at 125 Hz
    could be on either side, and the wrong one's full step (6.8 rad/s², 23 N·m on a UR5)
    was the largest error of a session. With the grid's velocities ``vel_grid`` (n,), the
    frames' velocities ``vel_frames`` (m,) so too: their side's, carried from its grid
    sample at its acceleration (interpolated, the velocity's kink at a step was cut
    short: 2–4 mrad/s within 5 ms of a step at 79 Hz)."""
    if not len(at) or len(t_grid) < 3:
        return
    k = np.clip(_nearest(at), 1, len(t_grid) - 2)
    # from the step's own sample, not the grid's first: a block of a long session's first
    # sample is another, and ns as floats round differently from it (by 256 ns)
    t_step = t_grid[k] + (at - k) * period
    lo = np.searchsorted(t_frames, t_grid[k - 1], side="right")
    hi = np.searchsorted(t_frames, t_grid[k + 1], side="left")
    sd = np.zeros(len(at)) if spread is None or not len(spread) else spread * period
    # every step's frames at once; a frame two steps reach takes the later one's
    counts = np.maximum(hi - lo, 0)
    if not counts.sum():
        return
    j_of = np.repeat(np.arange(len(k)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    idx = np.repeat(lo, counts) + (np.arange(len(j_of)) - first)
    last = len(idx) - 1 - np.unique(idx[::-1], return_index=True)[1]
    j, i = j_of[last], idx[last]
    before, after = acc_grid[k[j] - 1], acc_grid[k[j] + 1]
    soft = sd[j] > 0
    js, ih = j[soft], i[~soft]
    z = (t_frames[i[soft]] - t_step[js]) / (sd[js] * math.sqrt(2.0))
    past = 0.5 * np.array([math.erfc(-v) for v in z.tolist()])
    acc_frames[i[soft]] = before[soft] + past * (after[soft] - before[soft])
    hard = t_frames[ih] >= t_step[j[~soft]]
    acc_frames[ih] = np.where(hard, after[~soft], before[~soft])
    if vel_frames is None or vel_grid is None:
        return
    kj = k[j]
    v_before = vel_grid[kj - 1] + before * ((t_frames[i] - t_grid[kj - 1]) * 1e-9)
    v_after = vel_grid[kj + 1] - after * ((t_grid[kj + 1] - t_frames[i]) * 1e-9)
    vel_frames[i[soft]] = v_before[soft] + past * (v_after[soft] - v_before[soft])
    vel_frames[ih] = np.where(hard, v_after[~soft], v_before[~soft])


#: a piece between two steps is fitted whole when it is at most this many half-windows long
#: (2.4 s: a move's ramp, cruise or dwell lasts 0.07–1 s, two steps missed between two found
#: 2.8 s; a block of a long session, read 3 s beyond its edges, sees every such piece whole
#: and its ends' steps found as the whole finds them, so it fits what the whole fits)
PIECE_MAX = 24
#: the fewest samples strictly inside a piece fitted whole (a quadratic: three parameters)
PIECE_MIN = 8
#: a piece is one quadratic when its residual is within this many standard deviations of
#: the χ² of white noise with its degrees of freedom
PIECE_Z = 4.0


def fit_pieces(
    x: F64,
    at: F64,
    sigma: float,
    half: int,
    period_s: float,
    acc: F64,
    vel: F64 | None,
) -> NDArray[np.bool_]:
    """Overwrite ``acc`` (and ``vel``) of ``x`` (n,) between two steps ``at`` (grid
    positions, ascending) with the derivatives of one least-squares quadratic through all
    the samples between them, where that quadratic leaves no more than white noise of
    ``sigma`` would (χ² within :data:`PIECE_Z` σ of its degrees of freedom): between the
    steps of a trapezoidal profile the position is one quadratic, and a fit over the whole
    piece (0.07–1 s) has a fraction of the noise of the ±``half`` windows about each sample
    (at 500 Hz with 5 µrad, 0.004 → 1e-4 rad/s²). Pieces longer than :data:`PIECE_MAX`
    half-windows, with fewer than :data:`PIECE_MIN` samples, or before the first step and
    after the last (a block's edge may cut them) keep their values. Returns the samples
    (n,) so fitted."""
    n = len(x)
    done = np.zeros(n, bool)
    if len(at) < 2 or n < PIECE_MIN:
        return done
    # the samples strictly inside each piece (a sample on a step belongs to neither)
    first = np.floor(at[:-1]).astype(np.int64) + 1
    last = np.ceil(at[1:]).astype(np.int64) - 1
    first, last = np.clip(first, 0, n - 1), np.clip(last, 0, n - 1)
    count = last - first + 1
    keep = (count >= PIECE_MIN) & (at[1:] - at[:-1] <= PIECE_MAX * half)
    first, last, count = first[keep], last[keep], count[keep]
    if not len(first):
        return done
    starts, piece, idx, u, scale = _piece_rows(first, last)
    y = x[idx] - x[first][piece]  # (less each piece's first sample: no cancellation)
    c3, res3 = _piece_quadratics(u, y[:, None], starts, piece)
    c, res = c3[:, :, 0], res3[:, 0]
    chi2 = np.add.reduceat(res * res, starts) / max(sigma, SIGMA_FLOOR) ** 2
    dof = count - 3.0
    good = chi2 <= dof + PIECE_Z * np.sqrt(2.0 * dof)
    sel = good[piece]
    i, cs, sc = idx[sel], c[sel], (scale[piece] * period_s)[sel]
    acc[i] = 2.0 * cs[:, 2] / sc**2
    if vel is not None:
        vel[i] = (cs[:, 1] + 2.0 * cs[:, 2] * u[sel]) / sc
    done[i] = True
    return done
