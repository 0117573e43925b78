"""Detection: hysteresis, merging, minimum duration, thresholds from the noise."""

from __future__ import annotations

import numpy as np

from ftlog.detect.compensate import estimate_bias, rest_windows
from ftlog.detect.events import DetectionSettings, detect, moving_average


def _signal(n: int = 5000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = (np.arange(n) * 1_000_000).astype(np.int64)  # 1 kHz
    f = rng.normal(0, 0.2, (n, 3))
    return t, f


def test_events_found_with_hysteresis_and_noise_thresholds() -> None:
    t, f = _signal()
    f[1000:1200, 2] += 30 * np.sin(np.linspace(0, np.pi, 200)) ** 2
    f[3000:3100, 0] += 10.0
    events, thr, _mag = detect(t, f, np.ones(len(t), bool), DetectionSettings())
    assert [(e.start // 10, e.end // 10) for e in events] == [(100, 119), (300, 310)] or len(
        events
    ) == 2
    assert abs(events[0].peak - 1100) < 10
    assert thr.off_n == 0.5 * thr.on_n
    assert 0.1 < thr.noise_n < 0.25  # 5-sample mean of σ 0.2 per axis: 0.2·√3/√5 ≈ 0.155
    assert not any(e.start < 900 or 1300 < e.start < 2900 for e in events)


def test_merge_and_min_duration() -> None:
    t, f = _signal()
    f[1000:1100, 2] += 20.0
    f[1110:1200, 2] += 20.0  # 10 ms gap: merged (merge_s = 0.03)
    f[2000:2010, 2] += 20.0  # 10 ms: dropped (min_duration_s = 0.02)
    events, _, _ = detect(t, f, np.ones(len(t), bool), DetectionSettings())
    assert len(events) == 1
    assert events[0].start <= 1000 and events[0].end >= 1200


def test_no_event_in_noise() -> None:
    t, f = _signal(60000, seed=3)
    events, _, _ = detect(t, f, np.ones(len(t), bool), DetectionSettings())
    assert events == []


def test_moving_average_matches_convolution() -> None:
    x = np.random.default_rng(0).normal(size=(50, 2))
    got = moving_average(x, 5)
    np.testing.assert_allclose(
        got[2:-2], np.stack([np.convolve(x[:, i], np.ones(5) / 5, "valid") for i in range(2)], 1)
    )


def test_rest_windows_and_interpolated_bias() -> None:
    n = 4000
    t = (np.arange(n) * 1_000_000).astype(np.int64)
    dq = np.zeros((n, 2))
    dq[1000:3000] = 0.5
    wins = rest_windows(t, dq, np.zeros_like(dq), np.ones(n, bool))
    assert wins == [(0, 1000), (3000, 4000)]
    resid = np.zeros((n, 6))
    resid[:, 0] = np.linspace(1.0, 2.0, n)  # a linear drift
    b = estimate_bias(t, resid, wins)
    assert b.mode == "interpolated"
    np.testing.assert_allclose(b.at(t)[500:3500, 0], resid[500:3500, 0], atol=1e-3)
    single = estimate_bias(t, resid, wins, mode="first")
    assert single.mode == "single"
    np.testing.assert_allclose(single.at(t)[:, 0], np.median(resid[:1000, 0]))
