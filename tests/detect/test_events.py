"""Detection: hysteresis, merging, minimum duration, thresholds from the noise."""

from __future__ import annotations

import numpy as np
import pytest

from ftlog.detect.clock import coarse_offset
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


def test_noise_level_leaves_contacts_out() -> None:
    """The detection's noise from stretches of time: light pushes filling 30 % of a session
    (1.5 N, 3 s each) leave it at the sensor's, where the plain median absolute deviation
    rose 1.3×; a clean session gives what the plain one gives; a short one is the plain
    one."""
    from ftlog.detect.events import noise_level, robust_sigma

    rng = np.random.default_rng(8)
    t = np.arange(0, 30_000_000_000, 10_000_000, dtype=np.int64)  # 30 s at 100 Hz
    f = rng.normal(0.0, 0.2, (len(t), 3))
    ok = np.ones(len(t), bool)
    floor = float(np.sqrt(3) * 0.2)
    assert noise_level(f, ok, t) == pytest.approx(floor, rel=0.06)
    pushed = f.copy()
    s = t * 1e-9
    for t0 in (3.0, 13.0, 23.0):
        on = (s >= t0) & (s < t0 + 3.0)
        pushed[on] += [1.2, -0.9, 0.0]
    plain = float(np.linalg.norm(robust_sigma(pushed)))
    assert plain > 1.25 * floor
    assert noise_level(pushed, ok, t) == pytest.approx(floor, rel=0.08)
    short = slice(0, 300)  # 3 s: too few stretches to take a median over
    assert noise_level(pushed[short], ok[short], t[short]) == pytest.approx(
        float(np.linalg.norm(robust_sigma(pushed[short])))
    )


def test_a_push_swinging_around_the_levels_is_one_event() -> None:
    """A 3 s push at 100 Hz whose force swings at 10 Hz about the levels (on 2 N, off 1 N):
    half-second stretches of swings from 0.7 to 2.3 N (down through off, up past on)
    between stretches from 1.15 to 1.85 N (above off, never on), a 40 ms slip below off
    between stretches. The quiet stretches belong to it, so it
    is one event from its first run to its last; run by run they were dropped and the push
    came out as three events. Two pushes farther apart than ``merge_s`` stay two; a lone
    run above off that never passes on is none."""
    from ftlog.detect.events import reaching

    dt = 0.01
    t = (np.arange(0, 12.0, dt) * 1e9).astype(np.int64)
    s = t * 1e-9
    f = np.zeros((len(t), 3))
    for t0 in (2.0, 5.4):  # 0.4 s apart
        on = (s >= t0) & (s < t0 + 3.0 if t0 == 2.0 else s < t0 + 1.0)
        u = s[on] - t0
        swing = np.where(np.sin(2 * np.pi * 1.0 * u) > 0, 0.8, 0.35)
        f[on, 0] = 1.5 + swing * np.sin(2 * np.pi * 10.0 * s[on])
        f[on, 0] = np.where((u % 0.5) < 0.04, 0.5, f[on, 0])  # a slip at each stretch's start
    f[(s >= 9.0) & (s < 9.3), 1] = 1.5  # above off, never on
    st = DetectionSettings(on_n=2.0, off_n=1.0, smooth_s=0.0)
    events, _, _ = detect(t, f, np.ones(len(t), bool), st)
    assert [(round(s[e.start], 2), round(s[e.end - 1], 2)) for e in events] == [
        (2.04, 4.99),
        (5.44, 6.39),
    ]
    # the rule alone: groups by gaps, kept whole when any run of them passes on
    starts = np.array([0, 10, 30, 100])
    ends = np.array([5, 20, 40, 110])
    cmax = np.array([1.5, 2.5, 1.2, 1.8])
    keep = reaching(t, starts, ends, cmax, 2.0, 0.15, len(t))
    assert keep.tolist() == [True, True, True, False]
    # runs over half the frames: the off level does not part contact from the rest
    assert reaching(t, starts, ends, cmax, 2.0, 0.15, 60).tolist() == [False, True, False, False]


def test_a_held_light_push_is_found_by_the_sustained_scale() -> None:
    """At 100 Hz in 0.2 N of noise an axis, the short scale's on level is 6 × 0.35 N: a
    3 s push swinging between 0.9 and 1.7 N at 10 Hz never passes it. The sustained scale
    (0.1 s, √10 less noise) holds all of it: one event from the push's start to its end,
    within the averaging's half window, its peak the short scale's."""
    dt = 0.01
    t = (np.arange(0, 30.0, dt) * 1e9).astype(np.int64)
    s = t * 1e-9
    f = np.random.default_rng(5).normal(0, 0.2, (len(t), 3))
    d = np.array([0.6, -0.48, 0.64])  # a unit direction
    for t0 in (5.0, 15.0):
        on = (s >= t0) & (s < t0 + 3.0)
        f[on] += np.outer(1.3 + 0.4 * np.sin(2 * np.pi * 10.0 * (s[on] - t0)), d)
    ok = np.ones(len(t), bool)
    events, thr, mag = detect(t, f, ok, DetectionSettings())
    assert thr.on_n > 1.9 and thr.sustain_on_n < 1.0 and thr.sustain_samples == 10
    short, _, _ = detect(t, f, ok, DetectionSettings(sustain_min_s=1e9))
    assert short == []  # the short scale alone
    assert len(events) == 2
    for e, t0 in zip(events, (5.0, 15.0), strict=True):
        assert abs(s[e.start] - t0) <= 0.05 and abs(s[e.end - 1] - (t0 + 3.0)) <= 0.06
        assert mag[e.peak] == mag[e.start : e.end].max()


def test_a_slow_error_under_a_newton_is_no_sustained_contact() -> None:
    """A slow compensation error (a badly modelled robot's, 1 N for a second) passes the
    sustained scale's levels in little noise, but its peak stays under ``on_min_n``: no
    event. A held 1.6 N is one."""
    t, f = _signal(20000, seed=2)
    f *= 0.25  # 0.05 N an axis
    s = t * 1e-9
    f[:, 0] += 1.0 * np.exp(-0.5 * ((s - 5.0) / 0.3) ** 2)
    f[(s >= 12.0) & (s < 13.0), 1] += 1.6
    events, thr, _ = detect(t, f, np.ones(len(t), bool), DetectionSettings())
    assert thr.sustain_on_n == pytest.approx(0.75)
    assert [round(s[e.start]) for e in events] == [12]


@pytest.mark.parametrize("hz", [100.0, 1000.0])
def test_the_sustained_scale_keeps_two_contacts_apart(hz: float) -> None:
    """Two 40 N contacts 0.25 s apart are two events (farther than ``merge_s``), 0.15 s
    apart one, as on the short scale alone: averaging over 0.1 s narrows the gap between
    the sustained scale's runs, and its merge gap is narrowed with it."""
    dt = 1.0 / hz
    t = (np.arange(0, 10.0, dt) * 1e9).astype(np.int64)
    s = t * 1e-9
    base = np.random.default_rng(0).normal(0, 0.2, (len(t), 3))
    ok = np.ones(len(t), bool)
    for gap, n in ((0.25, 2), (0.35, 2), (0.15, 1)):
        f = base.copy()
        f[(s >= 3.0) & (s < 3.2), 2] += 40.0
        f[(s >= 3.2 + gap) & (s < 3.4 + gap), 2] += 40.0
        events, _, _ = detect(t, f, ok, DetectionSettings())
        short, _, _ = detect(t, f, ok, DetectionSettings(sustain_min_s=1e9))
        assert len(events) == len(short) == n, gap


def test_a_coarse_clock_offset_is_found_to_a_step() -> None:
    """Readings of a moving robot's load (sines of a few seconds) with the prediction late
    by 1.23 s, a bias, noise and two contacts: the shift is found to half a step (20 ms
    steps); none is when the clocks agree, or when the robot does not move."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 40.0, 1e-3)
    t_ns = np.round(t * 1e9).astype(np.int64)
    truth = np.stack([20 * np.sin(2 * np.pi * f * t + k) for k, f in enumerate(
        (0.13, 0.21, 0.17, 0.09, 0.23, 0.11))], axis=1)  # fmt: skip
    truth[:, 3:] *= 0.05
    noise = rng.normal(0.0, 1.0, truth.shape) * np.array([0.2] * 3 + [0.01] * 3)
    measured = truth + np.array([2.4, -1.7, 3.1, 0.12, -0.08, 0.05]) + noise
    measured[5000:5300, :3] += 40.0  # contacts
    measured[21000:21200, :3] -= 60.0
    valid = np.ones(len(t), bool)
    m = 1230  # the prediction at wrench row k is the truth at k - m: the joints run ahead
    predicted = np.roll(truth, m, axis=0)
    found = coarse_offset(t_ns, measured, predicted, valid)
    assert found is not None and abs(found - 1.23) <= 0.010 + 1e-9
    assert coarse_offset(t_ns, measured, truth, valid) is None
    still = np.tile(truth[:1], (len(t), 1))
    assert coarse_offset(t_ns, still + noise, np.roll(still, m, axis=0), valid) is None


def test_a_wrench_convention_from_the_predicted_load() -> None:
    """The per-axis slopes of the readings against the prediction give the convention: a
    reversed reading and moments in N·mm are found; a sensor frame turned half a turn about
    z (x and y reversed, z not) is not taken for a reversed reading; a still robot, whose
    load does not change, tells nothing."""
    from ftlog.detect.convention import fit_convention

    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 30.0, 6000)[:, None]
    pred = np.hstack(
        [20 * np.sin(0.3 * t + k) + 5 * np.cos(0.7 * t * (k + 1)) for k in range(3)]
        + [4 * np.sin(0.4 * t + k) for k in range(3)]
    )
    noise = rng.normal(0.0, 1.0, pred.shape) * [0.2, 0.2, 0.2, 0.01, 0.01, 0.01]
    valid = np.ones(len(t), bool)
    bias = np.array([3.0, -2.0, 40.0, 0.1, 0.3, -0.2])
    for k, expect in (
        ([1, 1, 1, 1, 1, 1], (1.0, 1.0)),
        ([-1, -1, -1, -1, -1, -1], (-1.0, -1.0)),
        ([1, 1, 1, 1e3, 1e3, 1e3], (1.0, 1e-3)),
        ([-1, -1, 1, -1, -1, 1], (1.0, 1.0)),  # half a turn about z: sensor_link's warning
    ):
        s = fit_convention(pred * k + bias + noise, pred, valid)
        assert (s.force, s.moment) == expect, (k, s)
    still = np.broadcast_to(pred[0], pred.shape)
    s = fit_convention(-still + bias + noise, still, valid)
    assert not s.applied and np.isnan(s.slope_force)


def test_a_sensor_turned_against_its_frame_and_a_reversal_it_cannot_tell() -> None:
    """fit_mount finds a turn about any axis within a degree from the load's changes (the
    bias drifting, a tenth of the frames in contact) and says nothing of an unturned one;
    readings reversed where the motion excites no z (neither F_z nor M_z changes) are a
    reaction or half a turn about z alike: nothing applied, both named."""
    from scipy.spatial.transform import Rotation

    from ftlog.detect.convention import (
        ambiguity_warning,
        fit_convention,
        fit_mount,
        mount_warning,
    )

    rng = np.random.default_rng(2)
    t_ns = np.arange(20000, dtype=np.int64) * 1_000_000
    s = t_ns[:, None] * 1e-9
    pred = np.hstack(
        [20 * np.sin(0.3 * s + k) + 5 * np.cos(0.7 * s * (k + 1)) for k in range(3)]
        + [4 * np.sin(0.4 * s + k) for k in range(3)]
    )
    noise = rng.normal(0.0, 1.0, pred.shape) * [0.2, 0.2, 0.2, 0.01, 0.01, 0.01]
    drift = s * np.array([0.01, -0.02, 0.03, 0.001, 0.0, -0.001])
    push = np.zeros_like(pred)
    push[(t_ns // 1_000_000) % 1000 < 100, :3] = [10.0, 0.0, 30.0]
    valid = np.ones(len(t_ns), bool)
    for axis in ([0, 0, 1], [1, 0, 0], [0.6, 0.0, 0.8]):
        r = Rotation.from_rotvec(np.radians(25.0) * np.asarray(axis)).as_matrix()
        w = np.hstack((pred[:, :3] @ r.T, pred[:, 3:] @ r.T)) + noise + drift + push
        fit = fit_mount(t_ns, w, pred, valid)
        assert fit is not None and abs(fit.angle_deg - 25.0) < 1.0
        assert np.degrees(np.arccos(min(1.0, abs(float(fit.axis @ axis))))) < 2.0
        assert mount_warning(fit, "s") is not None
    assert mount_warning(fit_mount(t_ns, pred + noise + drift + push, pred, valid), "s") is None
    with np.errstate(all="raise"):  # a massless tool: no load predicted, nothing to fit
        assert fit_mount(t_ns, noise, np.zeros_like(pred), valid) is None
    flat = pred.copy()
    flat[:, [2, 5]] = 0.0  # no change along z, in force or moment
    half_z = flat * [-1, -1, 1, -1, -1, 1] + noise
    scale = fit_convention(half_z, flat, valid)
    assert not scale.applied and scale.ambiguous == "z"
    said = ambiguity_warning(scale)
    assert said is not None and "half a turn about z" in said
