"""Acceleration steps (trapezoidal velocity profiles) found in joint positions and fitted
across (:mod:`ftlog.io.accel_steps`): found where the simulator put them, not on smooth
motion nor on noise, the batch fits equal to one least-squares fit at a time, and the
frames between two joint samples on their side of the step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from ftlog.io import accel_steps as st
from ftlog.io.accel import choose_filter
from ftlog.io.frames import _filter_segment
from ftlog.sim.motion import SineTrajectory, ptp_moves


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
    found = st.find_steps(x, sig, half)
    every = np.unique(np.concatenate(found))
    off = np.abs(every[:, None] - true_at[None, :]).min(axis=1)
    assert (off <= 1.0).all(), off.max()
    assert np.median(off) <= 0.25
    inside = true_at[(true_at > 2 * half) & (true_at < len(t) - 2 * half)]
    missed = np.abs(inside[:, None] - every[None, :]).min(axis=1) > 1.0
    assert missed.mean() <= missed_share, missed.mean()


def test_smooth_motion_and_noise_have_no_steps() -> None:
    """Sums of sines whose quintic ramps start and stop them (jerk steps: a smooth
    junction), and white noise alone, in ten draws each: no step."""
    dt = 0.002
    t = np.arange(0.0, 30.0, dt)
    for seed in range(10):
        rng = np.random.default_rng(seed)
        amp = rng.uniform(0.25, 0.5, (6, 2))
        traj = SineTrajectory(
            np.zeros(6), amp, rng.uniform(0.08, 0.25, amp.shape), rng.uniform(0, 6, amp.shape), 30.0
        )
        q, _, _ = traj.state(t)
        x = q + rng.normal(0.0, 2e-5, q.shape)
        assert not any(len(f) for f in st.find_steps(x, np.full(6, 2e-5), st.half_width(dt)))
        noise = rng.normal(0.0, 1e-4, (len(t), 3))
        assert not any(len(f) for f in st.find_steps(noise, np.full(3, 1e-4), 50))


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
    import ftlog.io.frames as frames_module

    # no step found: the adaptive windows alone
    monkeypatch.setattr(frames_module, "find_steps", lambda x, s, h: [np.zeros(0)] * x.shape[1])
    acc0, _, _, none = _filter_segment(x, dt, filters, False)
    assert not any(len(f) for f in none) and all(len(f) for f in found)
    alone = float(np.sqrt(np.mean((acc0 - ddq)[far] ** 2)))
    assert with_steps < alone / 3.0, (with_steps, alone)
