"""Acceleration steps (trapezoidal velocity profiles) found in joint positions and fitted
across (:mod:`ftlog.timeline.accel_steps`): found where the simulator put them, not on smooth
motion nor on noise, the batch fits equal to one least-squares fit at a time, and the
frames between two joint samples on their side of the step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from ftlog.sim.motion import PtpTrajectory, SineTrajectory, ptp_moves
from ftlog.timeline import accel_steps as st
from ftlog.timeline.accel import choose_filter
from ftlog.timeline.frames import _filter_segment


def _moves(seed: int, hz: float, sigma: float, duration_s: float = 20.0) -> tuple:
    rng = np.random.default_rng(seed)
    q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
    traj = ptp_moves(q0, rng.uniform(0.5, 1.0, 6), duration_s, rng)
    dt = 1.0 / hz
    t = np.arange(0.0, duration_s, dt)
    q, _, ddq = traj.state(t)
    noisy = q + rng.normal(0.0, sigma, q.shape)
    steps = np.sort(
        np.concatenate(
            [
                [s0, s0 + r * m, s0 + (1 - r) * m, s0 + m]
                for s0, m, r in zip(traj.starts_s, traj.moves_s, traj.ramps, strict=True)
            ]
        )
    )
    return t, noisy, ddq, np.unique(np.round(steps / dt, 6)), dt


@pytest.mark.parametrize(
    ("hz", "sigma", "missed_share"), [(500.0, 2e-5, 0.25), (1000.0, 0.0, 0.1), (125.0, 1e-5, 0.5)]
)
def test_the_simulators_steps_are_found_where_they_are(
    hz: float, sigma: float, missed_share: float
) -> None:
    """Every step found is within a sample of a step of a move's profile (most within a
    quarter), and most steps are found: the weak ones go at the lower rates, where the
    ±0.1 s window holds a few dozen samples."""
    t, x, _, true_at, dt = _moves(3, hz, sigma)
    half = st.half_width(dt)
    sig = np.full(6, max(sigma, 1e-7))
    found = st.find_junctions(x, sig, half)
    assert not len(found.kinks)
    every = np.unique(np.concatenate(found.steps))
    off = np.abs(every[:, None] - true_at[None, :]).min(axis=1)
    assert (off <= 1.0).all(), off.max()
    assert np.median(off) <= 0.25
    inside = true_at[(true_at > 2 * half) & (true_at < len(t) - 2 * half)]
    missed = np.abs(inside[:, None] - every[None, :]).min(axis=1) > 1.0
    assert missed.mean() <= missed_share, missed.mean()


def _short_cruises(seed: int, hz: float, sigma: float, cruise_s: float) -> tuple:
    """Six moves of 0.6–1.2 s whose cruise lasts ``cruise_s``; positions and the steps
    (samples)."""
    rng = np.random.default_rng(seed)
    q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
    moves = rng.uniform(0.6, 1.2, 6)
    ramps = (1.0 - cruise_s / moves) / 2.0
    starts = 1.5 + np.concatenate(([0.0], np.cumsum(moves[:-1] + 0.5)))
    points = np.concatenate((q0[None], q0 + rng.uniform(-0.8, 0.8, (6, 6))))
    duration = float(starts[-1] + moves[-1] + 1.5)
    traj = PtpTrajectory(points, starts, moves, ramps, duration)
    t = np.arange(0.0, duration, 1.0 / hz)
    q, _, _ = traj.state(t)
    steps = np.concatenate(
        [starts, starts + ramps * moves, starts + (1 - ramps) * moves, starts + moves]
    )
    return q + rng.normal(0.0, sigma, q.shape), np.sort(steps) * hz


@pytest.mark.parametrize(
    ("hz", "sigma", "cruise_s", "missed"),
    [
        (1000.0, 0.0, 0.17, 0),
        (1000.0, 0.0, 0.09, 0),
        (500.0, 2e-5, 0.17, 0),
        (500.0, 2e-5, 0.12, 1),
        (500.0, 2e-5, 0.07, 0),
        (125.0, 1e-5, 0.17, 2),
        (125.0, 1e-5, 0.12, 2),
        (125.0, 1e-5, 0.09, 2),
    ],
)
def test_a_short_cruises_two_steps_are_both_found(
    hz: float, sigma: float, cruise_s: float, missed: int
) -> None:
    """A cruise of 0.07–0.17 s puts each of its two steps inside the other's wide window
    (and the second's skirt over the first's peak, or both in one short window, where they
    pass for a smooth junction): both are found within a sample (none farther than two), in
    five draws of six moves; before, a cruise of 0.16–0.17 s lost both to one kink 20 ms
    off, and the cruise's predicted wrench was a false contact. At 125 Hz (12 samples a
    half-window) all but two of the 24 in each draw, at 500 Hz and 0.12 s all but one."""
    for seed in range(5):
        x, true_at = _short_cruises(seed, hz, sigma, cruise_s)
        found = st.find_junctions(x, np.full(6, max(sigma, 1e-7)), st.half_width(1.0 / hz))
        every = np.unique(np.concatenate(found.steps))
        assert len(every)
        off = np.abs(true_at[:, None] - every[None, :]).min(axis=1)
        assert int((off > 1.0).sum()) <= missed, (seed, off.max())
        assert (np.abs(every[:, None] - true_at[None, :]).min(axis=1) <= 2.0).all(), seed


@pytest.mark.parametrize("hz", [500.0, 125.0, 1000.0])
def test_smooth_ramps_are_kinks_not_steps(hz: float) -> None:
    """Sums of sines whose quintic ramps start and stop them (jerk steps: smooth junctions),
    in ten draws: no step anywhere, and the four ends of the two ramps found as kinks within
    10 ms or seven samples (at 125 Hz the end of a ramp into the sines is placed up to
    52 ms early; one more kink at most, where a quintic over the wide window falls short of
    the ramp's curvature); white noise alone: nothing."""
    dt = 1.0 / hz
    t = np.arange(0.0, 30.0, dt)
    for seed in range(10):
        rng = np.random.default_rng(seed)
        amp = rng.uniform(0.25, 0.5, (6, 2))
        freq, phase = rng.uniform(0.08, 0.25, amp.shape), rng.uniform(0, 6, amp.shape)
        q, _, _ = SineTrajectory(np.zeros(6), amp, freq, phase, 30.0).state(t)
        x = q + rng.normal(0.0, 2e-5, q.shape)
        found = st.find_junctions(x, np.full(6, 2e-5), st.half_width(dt))
        assert not any(len(f) for f in found.steps), seed
        ends = np.array([1.5, 2.5, 27.5, 28.5])
        off = np.abs(found.kinks[None, :] * dt - ends[:, None]).min(axis=1)
        assert off.max() <= max(0.01, 7 * dt), (seed, found.kinks * dt)
        assert len(found.kinks) <= 5, (seed, found.kinks * dt)
        noise = rng.normal(0.0, 1e-4, (len(t), 3))
        nothing = st.find_junctions(noise, np.full(3, 1e-4), 50)
        assert not any(len(f) for f in nothing.steps) and not len(nothing.kinks)


def test_the_kink_fits_are_one_least_squares_fit_each() -> None:
    """The kinks' taps equal the derivative at the centre of ``numpy.linalg.lstsq``'s fit of
    a quintic plus ``(τ − d)₊³, ⁴, ⁵``."""
    wide, period = 30, 0.002
    offsets = np.array([-14, -3, 0, 6, 15])
    rng = np.random.default_rng(1)
    k = np.arange(-wide, wide + 1) / wide
    for deriv in (1, 2):
        taps = st._kink_taps(wide, offsets, deriv, period)
        for row, d in zip(taps, offsets, strict=True):
            y = rng.normal(size=2 * wide + 1)
            cols = [k**j for j in range(6)] + [
                np.clip(k - d / wide, 0, None) ** m for m in (3, 4, 5)
            ]
            coef = np.linalg.lstsq(np.stack(cols, axis=1), y, rcond=None)[0]
            at0 = coef[deriv] * math.factorial(deriv)
            for j, m in enumerate((3, 4, 5)):
                if d < 0:
                    at0 += (
                        coef[6 + j]
                        * math.factorial(m)
                        / math.factorial(m - deriv)
                        * (-d / wide) ** (m - deriv)
                    )
            np.testing.assert_allclose(row @ y, at0 / (wide * period) ** deriv, rtol=1e-8)


def test_the_batch_fits_are_one_least_squares_fit_each() -> None:
    """The taps of every key (one or two steps in the window, near its edges too) equal the
    derivative at the centre of ``numpy.linalg.lstsq``'s fit of a quadratic plus a
    ``(τ − d)₊²`` column per step (a step beyond the edge share cuts the window)."""
    half, period = 20, 0.004
    keys = np.array([[3], [-7], [0], [-19], [18]])
    pairs = np.array([[-12, 9], [-3, 4], [-18, 2]])
    rng = np.random.default_rng(0)
    for offsets in (keys, pairs):
        for deriv in (1, 2):
            taps = st._taps(half, offsets, deriv, period)
            for row, d in zip(taps, offsets, strict=True):
                y = rng.normal(size=2 * half + 1)
                k = np.arange(-half, half + 1)
                keep = np.ones(len(k), bool)
                cols = [np.ones(len(k)), k, k**2.0]
                for dj in d:
                    if abs(dj) > st.EDGE_SHARE * half:
                        keep &= (k >= dj) if dj < 0 else (k < dj)
                    else:
                        cols.append(np.clip(k - dj, 0, None) ** 2.0)
                a = np.stack(cols, axis=1)[keep]
                coef = np.linalg.lstsq(a, y[keep], rcond=None)[0]
                at0 = coef[deriv] * math.factorial(deriv)
                for j, dj in enumerate([dj for dj in d if abs(dj) <= st.EDGE_SHARE * half]):
                    if dj < 0:
                        at0 += coef[3 + j] * (2.0 * -dj if deriv == 1 else 2.0)
                np.testing.assert_allclose(row @ y, at0 / period**deriv, rtol=1e-8, atol=1e-6)


def test_frames_between_two_joint_samples_take_their_side() -> None:
    t_grid = np.arange(10) * 2e6
    acc_grid = np.array([0, 0, 0, 0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0])
    t_frames = np.arange(0, 18_000_001, 1_000_000)
    acc_frames = np.interp(t_frames, t_grid, acc_grid)
    st.side_of_step(t_frames, acc_frames, t_grid, acc_grid, np.array([3.25]), 2e6)
    want = np.where(t_frames < 6.5e6, 0.0, 3.0)
    np.testing.assert_array_equal(acc_frames, want)


def test_frames_by_an_uncertain_step_take_both_sides_by_their_chance() -> None:
    """With the step's instant known to σ, a frame takes ``before + Φ(Δt / σ) (after −
    before)``: half of each at the estimate, its own side beyond a few σ (scipy's normal
    distribution as the oracle)."""
    t_grid = np.arange(10) * 2e6
    acc_grid = np.array([0, 0, 0, 0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0])
    t_frames = np.arange(5_000_000, 8_000_001, 100_000)
    acc_frames = np.interp(t_frames, t_grid, acc_grid)
    sigma = 0.1  # samples: 0.2 ms
    st.side_of_step(
        t_frames, acc_frames, t_grid, acc_grid, np.array([3.25]), 2e6, np.array([sigma])
    )
    inside = (t_frames > t_grid[2]) & (t_frames < t_grid[4])
    want = 3.0 * stats.norm.cdf((t_frames - 6.5e6) / (sigma * 2e6))
    np.testing.assert_allclose(acc_frames[inside], want[inside], rtol=1e-12, atol=1e-12)
    assert acc_frames[t_frames == 6_500_000][0] == pytest.approx(1.5)


def test_chi2_quantiles() -> None:
    for dof in (1, 2, 3, 6, 7, 12):
        for p in (1e-3, 1e-6):
            assert st.chi2_quantile(dof, p) == pytest.approx(stats.chi2.isf(p, dof), rel=1e-9)


def test_the_filter_follows_the_steps_of_a_move(monkeypatch: pytest.MonkeyPatch) -> None:
    """Through :func:`_filter_segment` (the frame table's path): a UR5 moving point to point
    at 500 Hz with 2e-5 rad of noise; away from the instants of the steps (where no sample
    can say which side it is on), the acceleration error falls from the adaptive windows'
    alone by more than three times."""
    t, x, ddq, true_at, dt = _moves(5, 500.0, 2e-5, 30.0)
    filters = [choose_filter(x[:, c], dt) for c in range(6)]
    acc, _, _, found = _filter_segment(x, dt, filters, False)
    far = np.abs(np.arange(len(t))[:, None] - true_at[None, :]).min(axis=1) > 2
    far[:150], far[-150:] = False, False
    with_steps = float(np.sqrt(np.mean((acc - ddq)[far] ** 2)))
    import ftlog.timeline.frames as frames_module

    # nothing found: the adaptive windows alone
    monkeypatch.setattr(
        frames_module,
        "find_junctions",
        lambda x, s, h: st.Junctions([np.zeros(0)] * x.shape[1], np.zeros(0)),
    )
    acc0, _, _, none = _filter_segment(x, dt, filters, False)
    assert not any(len(f) for f in none.steps) and all(len(f) for f in found.steps)
    alone = float(np.sqrt(np.mean((acc0 - ddq)[far] ** 2)))
    assert with_steps < alone / 3.0, (with_steps, alone)


def test_the_filter_follows_the_kinks_of_a_ramp(monkeypatch: pytest.MonkeyPatch) -> None:
    """Through :func:`_filter_segment`: the UR5's sines with quintic ramps at 500 Hz and
    2e-5 rad of noise; the acceleration error over the session falls by half or more from
    the adaptive windows' alone (most of it was within 0.1 s of the ramps' ends)."""
    import ftlog.timeline.frames as frames_module

    dt = 0.002
    t = np.arange(0.0, 30.0, dt)
    rng = np.random.default_rng(4)
    amp = rng.uniform(0.25, 0.5, (6, 2))
    freq, phase = rng.uniform(0.08, 0.25, amp.shape), rng.uniform(0, 6, amp.shape)
    q, _, ddq = SineTrajectory(np.zeros(6), amp, freq, phase, 30.0).state(t)
    x = q + rng.normal(0.0, 2e-5, q.shape)
    filters = [choose_filter(x[:, c], dt) for c in range(6)]
    acc, _, _, found = _filter_segment(x, dt, filters, False)
    monkeypatch.setattr(
        frames_module,
        "find_junctions",
        lambda x, s, h: st.Junctions([np.zeros(0)] * x.shape[1], np.zeros(0)),
    )
    acc0, _, _, _ = _filter_segment(x, dt, filters, False)
    inner = slice(300, -300)
    with_kinks = float(np.sqrt(np.mean((acc - ddq)[inner] ** 2)))
    alone = float(np.sqrt(np.mean((acc0 - ddq)[inner] ** 2)))
    assert len(found.kinks) == 4
    assert with_kinks < 0.5 * alone, (with_kinks, alone)


@pytest.mark.parametrize("taps", [11, 101])
def test_the_detectors_correlation_is_numpys(taps: int) -> None:
    """Short taps one axpy each, long ones by overlap-save FFT blocks: both
    ``numpy.correlate``'s valid part."""
    from ftlog.timeline.savgol import correlate_valid

    rng = np.random.default_rng(taps)
    x, c = rng.normal(size=20_000), rng.normal(size=taps)
    np.testing.assert_allclose(correlate_valid(x, c), np.correlate(x, c, "valid"), atol=1e-10)
    # several columns at once (the junctions' detector), its blocks split between threads
    xs = rng.normal(size=(20_003, 3))
    got = correlate_valid(xs, c)
    for k in range(3):
        np.testing.assert_allclose(got[:, k], np.correlate(xs[:, k], c, "valid"), atol=1e-10)


def test_a_steps_spread_from_the_fall_of_its_evidence() -> None:
    """χ² falling as ``(δ − δ₀)² / σ²`` about its top gives σ back (a peak within the row,
    and one at its end); a flat row gives half a sample."""
    d = np.asarray(st._SIXTEENTHS)
    for d0, sigma in ((0.03, 0.05), (-0.2, 0.2), (0.5, 0.1)):
        got = st._spread((100.0 - (d - d0) ** 2 / sigma**2)[None, :])
        assert got[0] == pytest.approx(sigma, rel=1e-9 if abs(d0) < 0.5 else 0.6)
    assert st._spread(np.ones((1, len(d))))[0] == 0.5


def test_the_tap_caches_when_full_give_each_call_its_own_taps(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A call that finds the caches full gets the taps of its own offsets (the cache
    emptied, not what it held before): the steps' and the kinks' alike."""
    monkeypatch.setattr(st, "_KINK_TAPS_MAX", 4)
    monkeypatch.setattr(st, "_STEP_TAPS", {})
    monkeypatch.setattr(st, "_KINK_TAPS", {})
    half, base = 10, 10 * st.FIT_PARTS
    st._step_taps(half, 1, np.array([0, 5, 9]) + base, 2, 0.002)
    code = np.array([0, 5, 9, 11, 13, 15]) + base
    got = st._step_taps(half, 1, code, 2, 0.002)
    want = st._taps(half, ((code - base) / st.FIT_PARTS)[:, None], 2, 0.002)
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    st._kink_taps(10, np.array([0.5, 1.0]), 2, 0.002)
    offs = np.array([0.5, 1.0, 1.5, 2.0, 2.5])
    kinks = st._kink_taps(10, offs, 2, 0.002)
    assert np.allclose(kinks, st._kink_taps_new(10, offs, 2) / (10 * 0.002) ** 2)
