"""Time constants in seconds at every rate (#13): the frame table and detection hold from
50 Hz to 10 kHz of wrench and 20 Hz to 10 kHz of joints, joints slower or faster than the
wrench, with and without velocities; the adaptive acceleration filter against fixed ones."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftlog.detect.events import DetectionSettings, detect
from ftlog.io.recording import JointStream, WrenchStream
from ftlog.timeline.accel import choose_filter, min_window, odd_window
from ftlog.timeline.frames import build_frames
from ftlog.timeline.savgol import savgol_filter

RATES_W = (50.0, 100.0, 125.0, 500.0, 1000.0, 10_000.0)
RATES_J = (20.0, 79.0, 100.0, 500.0, 1000.0, 10_000.0)


def _motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two joints: a slow sum of sines and a faster one (exact q, dq, ddq)."""
    w1, w2 = 2 * np.pi * 0.2, 2 * np.pi * 0.7
    q = np.column_stack([0.4 * np.sin(w1 * t), 0.2 * np.sin(w2 * t + 1.0)])
    dq = np.column_stack([0.4 * w1 * np.cos(w1 * t), 0.2 * w2 * np.cos(w2 * t + 1.0)])
    ddq = np.column_stack([-0.4 * w1**2 * np.sin(w1 * t), -0.2 * w2**2 * np.sin(w2 * t + 1.0)])
    return q, dq, ddq


def _streams(
    w_hz: float, j_hz: float, velocities: bool, noise: float, rng: np.random.Generator, dur: float
) -> tuple[WrenchStream, JointStream]:
    tj = np.sort(np.arange(0, dur, 1 / j_hz) + rng.normal(0, 0.02 / j_hz, round(dur * j_hz)))
    tw = np.arange(0, dur, 1 / w_hz)
    q, dq, _ = _motion(tj)
    q = q + rng.normal(0, noise, q.shape)
    vel = dq if velocities else np.full_like(q, np.nan)
    j = JointStream("/joint_states", (tj * 1e9).astype(np.int64), ["a", "b"], q, vel)
    w = WrenchStream("/w", "s", (tw * 1e9).astype(np.int64), rng.normal(0, 0.2, (len(tw), 6)))
    return w, j


@settings(max_examples=40, deadline=None)
@given(
    w_hz=st.sampled_from(RATES_W),
    j_hz=st.sampled_from(RATES_J),
    velocities=st.booleans(),
    noise=st.sampled_from((0.0, 2e-6, 2e-5)),
    window=st.sampled_from((None, 0.005, 0.06, 0.07, 0.3)),
    seed=st.integers(0, 2**16),
)
def test_frame_table_at_any_rate(
    w_hz: float, j_hz: float, velocities: bool, noise: float, window: float | None, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    w, j = _streams(w_hz, j_hz, velocities, noise, rng, 6.0)
    warnings: list[str] = []
    fr = build_frames(w, j, ["a", "b"], accel_window_s=window, warnings=warnings)
    assert fr.valid.sum() > 0.8 * len(fr.t_ns)
    for jf in fr.accel.joints.values():
        assert jf.window % 2 == 1 and jf.window >= min_window(jf.order)
    t = fr.t_ns[fr.valid] * 1e-9
    q, _, ddq = _motion(t)
    # positions within what linear interpolation of the joints' own samples can give
    h = 1 / j_hz
    assert (
        np.abs(fr.q[fr.valid] - q).max()
        <= 0.5 * (2 * np.pi * 0.7) ** 2 * 0.2 * h**2 + 6 * noise + 1e-6
    )
    assert np.isfinite(fr.ddq[fr.valid]).all() and np.isfinite(fr.dq[fr.valid]).all()
    # accelerations: away from the ends, within 8 % of the motion's 3.9 rad/s² once
    # the joints come faster than 50 Hz (slower ones leave too few samples per period)
    if j_hz >= 79 and window is None:
        mid = (t > 1.0) & (t < 5.0)
        err = np.abs(fr.ddq[fr.valid][mid] - ddq[mid])
        assert float(np.sqrt(np.mean(err**2))) < 0.3
    # detection on this frame table: settings in seconds at any rate, no event in pure noise
    events, thr, _ = detect(fr.t_ns, fr.wrench[:, :3], fr.valid, DetectionSettings())
    assert thr.smooth_samples >= 1
    assert len(events) <= 1


@pytest.mark.parametrize("w_hz", RATES_W)
def test_an_oscillating_push_is_one_event(w_hz: float) -> None:
    """A 1–2 N push for 3 s oscillating at 10 Hz around the threshold (stick-slip)."""
    rng = np.random.default_rng(int(w_hz))
    t = np.arange(0, 10, 1 / w_hz)
    mag = np.where((t > 3) & (t < 6), 2.0 * (1 - 0.5 * (0.5 - 0.5 * np.cos(2 * np.pi * 10 * t))), 0)
    f = np.outer(mag, [0.6, 0.0, 0.8]) + rng.normal(0, 0.05, (len(t), 3))
    events, thr, _ = detect(
        (t * 1e9).astype(np.int64), f, np.ones(len(t), bool), DetectionSettings()
    )
    assert len(events) == 1, (len(events), thr)
    e = events[0]
    assert abs(t[e.start] - 3.0) < 0.3 and abs(t[e.end - 1] - 6.0) < 0.3


@pytest.mark.parametrize(
    ("window_s", "period_s", "order"),
    [(0.06, 0.01, 3), (0.062, 0.0127, 3), (0.001, 0.01, 5), (0.5, 1e-4, 7)],
)
def test_windows_are_valid_sample_counts(window_s: float, period_s: float, order: int) -> None:
    w = odd_window(window_s, period_s, order)
    assert w % 2 == 1 and w > order
    x = np.sin(np.arange(max(w, 64)) * period_s)
    savgol_filter(x, w, order, deriv=2, delta=period_s)  # accepted


def test_the_chosen_filter_beats_fixed_ones_on_noisy_joints() -> None:
    """Joint noise 2e-5 rad at 500 Hz: the session's choice has less acceleration error than
    the old fixed 62 ms cubic, and its predicted error is the right size."""
    rng = np.random.default_rng(7)
    dt = 0.002
    t = np.arange(0, 60, dt)
    q, _, ddq = _motion(t)
    x = q[:, 0] + rng.normal(0, 2e-5, len(t))
    jf = choose_filter(x, dt)
    assert 1.5e-5 < jf.noise < 2.5e-5

    def err(w: int, order: int) -> float:
        a = savgol_filter(x, w, order, deriv=2, delta=dt)
        return float(np.sqrt(np.mean((a - ddq[:, 0])[w:-w] ** 2)))

    chosen = err(jf.window, jf.order)
    assert chosen < 0.5 * err(odd_window(0.062, dt, 3), 3)
    assert 0.5 < chosen / jf.accel_error < 2.0
