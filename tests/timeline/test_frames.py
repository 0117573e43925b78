"""Alignment of joint states to the wrench clock and acceleration estimation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftlog.io.recording import JointStream, WrenchStream
from ftlog.io.stamps import repeats
from ftlog.timeline.frames import build_frames
from ftlog.timeline.joint_clock import regular_times, republished, roughness, smoother
from tests._fresh import modules_after_analyze

MOVING = Path(__file__).parents[2] / "fixtures" / "moving_6dof.mcap"


def _streams(t_j: np.ndarray, q: np.ndarray, dq: np.ndarray | None, t_w: np.ndarray):  # type: ignore[no-untyped-def]
    names = [f"j{i}" for i in range(q.shape[1])]
    vel = np.full_like(q, np.nan) if dq is None else dq
    js = JointStream("/joint_states", t_j, names, q, vel)
    ws = WrenchStream("/w", "s", t_w, np.zeros((len(t_w), 6)))
    return ws, js, list(names)


def test_interpolation_and_acceleration_of_a_smooth_motion() -> None:
    t_j = np.arange(0, 2_000_000_000, 2_000_000, dtype=np.int64)  # 500 Hz
    t_w = np.arange(10_000_000, 1_990_000_000, 1_000_000, dtype=np.int64)  # 1 kHz
    s = t_j * 1e-9
    q = np.column_stack([np.sin(2 * s), 0.5 * s**3])
    dq = np.column_stack([2 * np.cos(2 * s), 1.5 * s**2])
    ws, js, names = _streams(t_j, q, dq, t_w)
    fr = build_frames(ws, js, names)
    sw = t_w * 1e-9
    assert fr.valid.all() and fr.velocity_source == "message"
    np.testing.assert_allclose(fr.q[:, 0], np.sin(2 * sw), atol=2e-6)
    # a 62 ms cubic Savitzky–Golay window: 0.25 % amplitude error at 0.32 Hz
    np.testing.assert_allclose(fr.ddq[:, 0], -4 * np.sin(2 * sw), atol=0.004 * 4)
    np.testing.assert_allclose(fr.ddq[:, 1], 3 * sw, atol=1e-6)
    assert fr.accel.delay_s == 0.0 and fr.accel.window % 2 == 1


def test_velocity_differentiated_when_absent() -> None:
    t_j = np.arange(0, 1_000_000_000, 2_000_000, dtype=np.int64)
    s = t_j * 1e-9
    ws, js, names = _streams(t_j, np.column_stack([s**2]), None, t_j[10:-10])
    warnings: list[str] = []
    fr = build_frames(ws, js, names, warnings=warnings)
    assert fr.velocity_source == "savitzky-golay"
    np.testing.assert_allclose(fr.dq[:, 0], 2 * t_j[10:-10] * 1e-9, atol=1e-9)


def test_never_interpolates_across_a_gap() -> None:
    t_j = (
        np.concatenate([np.arange(0, 500, 2), np.arange(600, 1000, 2)]).astype(np.int64) * 1_000_000
    )
    t_w = np.arange(0, 1000, 1, dtype=np.int64) * 1_000_000
    q = (t_j * 1e-9)[:, None]
    ws, js, names = _streams(t_j, q, np.ones_like(q), t_w)
    warnings: list[str] = []
    fr = build_frames(ws, js, names, warnings=warnings)
    gap = (t_w > 498_000_000) & (t_w < 600_000_000)
    assert not fr.valid[gap].any() and np.isnan(fr.q[gap]).all()
    assert fr.valid[~gap & (t_w <= 998_000_000)].all()
    assert fr.n_gaps == 1
    assert any("1 gaps longer than 5 periods" in w for w in warnings)


def test_missing_joint_is_an_error() -> None:
    t = np.arange(10, dtype=np.int64) * 2_000_000
    ws, js, _ = _streams(t, np.zeros((10, 1)), None, t)
    with pytest.raises(Exception, match="has no state for URDF joints elbow"):
        build_frames(ws, js, ["j0", "elbow"])


def test_savgol_equals_scipy() -> None:
    """ftlog's numpy Savitzky–Golay (no scipy.signal import per process) is scipy's."""
    from scipy.signal import savgol_coeffs as sc
    from scipy.signal import savgol_filter as sf

    from ftlog.timeline.savgol import savgol_coeffs, savgol_filter

    rng = np.random.default_rng(0)
    for window in (5, 7, 31, 75):
        for order in (o for o in (2, 3, 5) if o < window):
            for deriv in (0, 1, 2):
                x = np.cumsum(rng.normal(size=(300, 3)), axis=0)
                ours = savgol_filter(x, window, order, deriv, 0.002)
                ref = sf(x, window, order, deriv=deriv, delta=0.002, mode="interp", axis=0)
                assert np.allclose(ours, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
                ref_c = sc(window, order, deriv=deriv, delta=0.002)[::-1]
                assert np.allclose(savgol_coeffs(window, order, deriv, 0.002), ref_c, rtol=1e-9)


@pytest.mark.parametrize("kind", ["noise", "drift", "integers", "ramp"])
def test_sliding_min_and_mean_are_scipys_to_the_bit(kind: str) -> None:
    """The envelope of the joint clock without scipy.ndimage's import: the same values as
    ``minimum_filter1d`` and ``uniform_filter1d`` (``mode="nearest"``), bit for bit, over
    lengths shorter and longer than the window, windows of one sample and even ones."""
    from scipy.ndimage import minimum_filter1d, uniform_filter1d

    from ftlog.timeline.sliding import running_mean, running_min

    rng = np.random.default_rng(7)
    edges = [(n, w) for n in (1, 2, 5) for w in (1, 2, 3, 8)]
    for n, w in edges + [
        (int(rng.integers(1, 2500)), int(rng.integers(1, 600))) for _ in range(150)
    ]:
        if kind == "noise":
            x = rng.standard_normal(n) * 10 ** rng.uniform(-6, 6)
        elif kind == "drift":  # large values changing slowly: the sums' rounding shows
            x = np.cumsum(rng.standard_normal(n)) * 1e5 + 1e9
        elif kind == "integers":  # ties everywhere
            x = rng.integers(-3, 3, n).astype(np.float64)
        else:
            x = rng.standard_normal(n) * 1e-3 - rng.uniform(0, 1) * np.arange(n)
        assert np.array_equal(running_min(x, w), minimum_filter1d(x, w, mode="nearest"))
        ours, ref = running_mean(x, w), uniform_filter1d(x, w, mode="nearest")
        assert np.array_equal(ours.view(np.int64), ref.view(np.int64))


def test_an_analysis_imports_no_scipy(tmp_path: Path) -> None:
    """``ftlog analyze`` (every output) leaves scipy's import (0.18 s of scipy.ndimage
    alone) to identification."""
    assert modules_after_analyze(MOVING, tmp_path, prefix="scipy") == []


def test_savgol_many_equals_each_filter_alone() -> None:
    """Several windows over shared FFT blocks (grouped several to a call, the last block
    shorter): each window's output is savgol_filter's (scipy's, test above), at every
    length from under one block to many blocks and a remainder."""
    from ftlog.timeline.savgol import FFT_GROUP, savgol_filter, savgol_many

    rng = np.random.default_rng(4)
    windows = [45, 63, 89, 125, 177]
    step = 4096 - 2 * (max(windows) // 2)  # the blocks' step for these windows
    for n in (177, 3000, 4096, step * FFT_GROUP, step * FFT_GROUP + 1, 9 * step + 17, 60_001):
        x = np.cumsum(np.cumsum(rng.normal(size=n))) * 1e-6
        for deriv in (1, 2):
            got = savgol_many(x, windows, 7, deriv, 0.002)
            for w, ours in zip(windows, got, strict=True):
                alone = savgol_filter(x, w, 7, deriv, 0.002)
                scale = np.abs(alone).max()
                np.testing.assert_allclose(ours, alone, rtol=0, atol=1e-9 * scale)


def _coarse_motion(bits: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A joint sampled at 500 Hz by an encoder of ``bits``: slow sines with a start from rest
    (positions, true accelerations, the quantum, the period)."""
    dt = 0.002
    t = np.arange(0.0, 20.0, dt)
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - 2.0) / 1.5, 0.0, 1.0))
    x = 0.3 * ramp * np.sin(2 * np.pi * 0.21 * t) + 0.2 * np.sin(2 * np.pi * 0.07 * t)
    acc = np.gradient(np.gradient(x, dt), dt)  # of the unquantized positions
    q = 2 * np.pi / 2**bits
    return np.round(x / q) * q, acc, np.full(1, q), dt


def test_ici_on_a_coarse_encoder_against_white_intervals() -> None:
    """12- to 14-bit encoders at 500 Hz: the quantum's sawtooth error is slow where the joint
    crosses few quanta a sample, and intervals sized for white noise take it for transients
    (the shortest, noisiest window wins there); the quantum's hard bound keeps the error
    near the session's best window's. A 20-bit one, whose joint crosses hundreds of quanta a
    sample, is filtered exactly as before."""
    from ftlog.timeline.accel import choose_filter, ici_derivatives, ladder, quantum

    for bits, better in ((12, True), (13, True), (14, True), (20, False)):
        xq, acc, _, dt = _coarse_motion(bits)
        step = quantum(xq)
        jf = choose_filter(xq, dt, step=step)
        ws = ladder(jf, len(xq))
        white, _ = ici_derivatives(xq, dt, jf.order, ws, jf.noise, False, jf.window)
        assert (jf.coarse_quantum == step) == better
        aware, _ = ici_derivatives(
            xq, dt, jf.order, ws, jf.noise, False, jf.window, jf.coarse_quantum
        )
        inner = slice(len(xq) // 20, -len(xq) // 20)
        err_w = float(np.sqrt(np.mean((white - acc)[inner] ** 2)))
        err_a = float(np.sqrt(np.mean((aware - acc)[inner] ** 2)))
        if better:
            assert err_a < 0.8 * err_w, (bits, err_a, err_w)  # measured 0.33-0.71×
        else:
            np.testing.assert_array_equal(aware, white)


def test_a_still_joint_has_no_acceleration_up_to_the_segment_ends() -> None:
    """A joint at rest for 2 s at both ends of a session, white position noise 2e-5 rad, ten
    noise draws: no acceleration anywhere in either rest. Before, the first and last
    half-window, where the filter's edge rows amplify the noise several times the centred
    taps', were tested against the centred taps' bound and carried inertial noise; and one
    sample beyond 3σ broke a still run, so a window of noise was kept (draws 7 and 11)."""
    from ftlog.timeline.accel import choose_filter
    from ftlog.timeline.frames import _filter_segment, noise_gain
    from ftlog.timeline.savgol import edge_rows, savgol_coeffs

    dt = 0.002
    t = np.arange(0.0, 12.0, dt)
    u = np.clip((t - 2.0) / 8.0, 0.0, 1.0)
    rest, moving = (t < 1.7) | (t > 10.3), (t > 2.5) & (t < 9.5)
    for draw in range(5, 15):
        rng = np.random.default_rng(draw)
        x = 0.4 * np.sin(np.pi * u) ** 3 + rng.normal(0.0, 2e-5, len(t))
        jf = choose_filter(x, dt)
        acc, _, still, _ = _filter_segment(x[:, None], dt, [jf], False)
        assert np.all(acc[rest, 0] == 0.0) and still[rest].all(), draw
        assert np.all(acc[moving, 0] != 0.0) and not still[moving].any(), draw
    g = noise_gain(101, 11, 3, 2, dt)
    assert g[50] == pytest.approx(np.linalg.norm(savgol_coeffs(11, 3, 2, dt)))
    np.testing.assert_allclose(g[:5], np.linalg.norm(edge_rows(11, 3, 2, dt, False), axis=1))
    assert g[0] > 5 * g[50] and g[-1] == pytest.approx(g[0], rel=1e-12)  # mirrored rows


def _held(pub_hz: float, upd_hz: float, still: tuple[float, float] = (4.0, 6.0), bits: int = 20):  # type: ignore[no-untyped-def]
    """A controller updating at ``upd_hz`` (a smooth motion, still over ``still`` s, 2^-bits
    rev quanta) and a driver publishing its latest update at ``pub_hz`` (jittered stamps):
    (message stamps, positions (M, 2), the controller's update times, whether each message
    is an update's first)."""
    rng = np.random.default_rng(3)
    u = np.arange(0.0, 10.0, 1.0 / upd_hz)
    a, b = still
    s = np.clip(u, None, a) + np.clip(u - b, 0.0, None)  # time spent moving
    q = np.stack((0.4 * np.sin(1.3 * s), 0.2 * np.cos(0.7 * s)), axis=1)
    step = 2 * np.pi / 2**bits
    q = np.round(q / step) * step
    if pub_hz == upd_hz:  # every message an update, stamped when it was made
        t = u + rng.normal(0.0, 30e-6, len(u))
        k = np.arange(len(u))
    else:
        t = np.arange(0.0, 10.0, 1.0 / pub_hz)
        t = np.sort(t + rng.normal(0.0, 30e-6, len(t)))
        k = np.maximum(np.searchsorted(u, t, side="right") - 1, 0)
    first = np.concatenate(([True], np.diff(k) > 0))
    t_ns = np.round(t * 1e9).astype(np.int64)
    return t_ns, q[k], np.round(u[k] * 1e9).astype(np.int64), first


@pytest.mark.parametrize(
    ("pub", "upd"),
    [(79.0, 40.0), (79.0, 60.0), (79.0, 75.0), (250.0, 100.0), (100.0, 33.0)],
)
def test_a_republishing_driver_is_seen_and_its_updates_timed(pub: float, upd: float) -> None:
    """The repeats of a driver publishing faster than its controller updates are dropped
    (those of the still stretch kept), and the updates put back on the controller's clock:
    the stamps were late by up to a publishing period (4–12.7 ms), within 1 ms after, and
    the motion smoother on that clock."""
    t, q, u, first = _held(pub, upd)
    drop = republished(t, q)
    moving = (t < 3.9e9) | (t > 6.1e9)
    assert (drop[moving] == ~first[moving]).all()
    assert not drop[(t > 4.1e9) & (t < 5.9e9)].any()  # the robot held still: kept
    kt, kq = t[~drop], q[~drop]
    fresh = ~repeats(kq)
    new, period, keep = regular_times(kt, fresh)
    assert period == pytest.approx(1e9 / upd, rel=2e-3)
    late_before = (kt - u[~drop])[fresh]
    late_after = (new - u[~drop])[fresh]
    assert np.abs(late_before).max() > 0.6e9 / pub
    assert np.abs(late_after).max() < 1e6
    assert keep[fresh].all() and (np.diff(new[keep]) > 0).all()
    assert keep.sum() >= len(keep) - 2  # at most the still stretch's last, before the motion
    assert (new[~fresh & keep] == kt[~fresh & keep]).all()  # the still stretch keeps its stamps
    assert smoother(kt, new, kq, keep)


def test_a_held_message_the_next_update_now_meets_is_left_out() -> None:
    """20 Hz over a 10 Hz controller: an update is first published 0 or 50 ms after it, so
    moved back it can meet the still stretch's last message (published just before it).
    That message is left out; kept, it stood a nanosecond from the update's stamp, and
    the motion's second differences (a session's inertia) exploded."""
    t, q, u, _ = _held(20.0, 10.0)
    drop = republished(t, q)
    kt, kq = t[~drop], q[~drop]
    fresh = ~repeats(kq)
    new, _, keep = regular_times(kt, fresh)
    assert not keep.all() and keep[fresh].all()
    assert np.diff(new[keep]).min() > 0.4 * 1e8  # nothing closer than 0.4 of a period
    assert np.abs(new - u[~drop])[fresh].max() < 5e6  # late by 0 or 50 ms before
    assert smoother(kt, new, kq, keep)


@pytest.mark.parametrize(("bits", "hz"), [(10, 125.0), (13, 500.0), (13, 1000.0), (14, 1000.0)])
def test_a_coarse_encoder_is_no_republishing_driver(bits: int, hz: float) -> None:
    """Every message a new sample of a coarse encoder, whose slow joints repeat their
    value for many messages (up to nine in ten): nothing dropped."""
    t, q, _, _ = _held(hz, hz, bits=bits)
    assert repeats(q).mean() > 0.2
    assert not republished(t, q).any()


def test_a_republishing_coarse_encoder_is_seen() -> None:
    """A 13-bit encoder's controller at 40 Hz under a 79 Hz driver: its repeats too."""
    t, q, _, first = _held(79.0, 40.0, bits=13)
    drop = republished(t, q)
    moving = (t < 3.9e9) | (t > 6.1e9)
    assert (drop[moving] == ~first[moving]).all()


def _arrivals(hz: float, delay_s: float, jitter_s: float = 0.0):  # type: ignore[no-untyped-def]
    """A smooth two-joint motion sampled at ``hz`` (each sample ``jitter_s`` off the regular
    clock) and stamped ``delay_s`` late on average (exponential delays, in order; 0: stamped
    when sampled): (stamps, positions (M, 2), sample times), ns."""
    rng = np.random.default_rng(5)
    s = np.arange(0.0, 12.0, 1.0 / hz) + rng.normal(0.0, jitter_s, round(12.0 * hz))
    q = np.stack((0.5 * np.sin(1.1 * s), 0.3 * np.cos(0.8 * s)), axis=1)
    u = np.round(s * 1e9).astype(np.int64)
    late = np.round(rng.exponential(delay_s * 1e9, len(u))).astype(np.int64) if delay_s else 0
    ramp = np.arange(len(u), dtype=np.int64) * 1000
    return np.maximum.accumulate(u + late - ramp) + ramp, q, u


@pytest.mark.parametrize(("hz", "delay_s"), [(79.0, 5e-4), (79.0, 2e-3), (500.0, 3e-4)])
def test_stamps_late_on_arrival_are_put_back_on_the_controllers_clock(
    hz: float, delay_s: float
) -> None:
    """Stamps that carry the messages' delays (median 0.35–1.4 ms): the samples on the
    controller's clock within 0.1 ms, a timing on which the motion is markedly smoother."""
    t, q, u = _arrivals(hz, delay_s)
    clock, period, _ = regular_times(t, np.ones(len(t), bool))
    assert period == pytest.approx(1e9 / hz, rel=1e-4)
    assert np.abs(t - u).max() > 2 * delay_s * 1e9
    assert np.abs(clock - u).max() < 0.1e6
    assert smoother(t, clock, q)
    assert roughness(clock, q) < 0.1 * roughness(t, q)


@pytest.mark.parametrize("hz", [79.0, 500.0])
def test_true_stamps_keep_their_timing(hz: float) -> None:
    """Samples taken 50 µs off a regular clock and stamped when taken: a regular clock would
    be wrong by that, and the motion is rougher on it, so the stamps stay."""
    t, q, u = _arrivals(hz, 0.0, 50e-6)
    assert (t == u + np.arange(len(t)) * 0).all()
    clock, _, _ = regular_times(t, np.ones(len(t), bool))
    assert not smoother(t, clock, q)


def test_intruding_messages_against_a_loop() -> None:
    """joint_state_publisher's zeros among a driver's messages, at random places (the first
    and last included) where the pose is far from them, are found, and nothing else: not on
    smooth motions at 20 Hz–1 kHz, with position noise or a 12-bit encoder's quanta."""
    from ftlog.timeline.joint_intruders import intruders

    rng = np.random.default_rng(4)
    for hz in (20.0, 79.0, 1000.0):
        t = np.arange(0.0, 20.0, 1.0 / hz)
        q = np.stack([0.4 * np.sin(2 * np.pi * f * t + f) + 0.3 for f in (0.1, 0.3, 0.7)], 1)
        noisy = q + rng.normal(0.0, 2e-5, q.shape)
        coarse = np.round(q / (2 * np.pi / 4096)) * (2 * np.pi / 4096)
        for clean in (q, noisy, coarse):
            assert not intruders(clean).any()
        # where the pose is far enough from the zeros to tell: 0.25 rad on a joint, and four
        # times the distance between the neighbours (at 20 Hz, a fast joint's 0.18 rad)
        skip = np.abs(np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)).max(axis=1)
        far = np.flatnonzero(np.abs(q).max(axis=1) > np.maximum(0.25, 4 * skip))
        far = far[(far % 3 == 0) & (far > 1) & (far < len(t) - 2)]
        bad = rng.choice(far, size=len(t) // 40, replace=False)
        bad = np.concatenate(([0, len(t) - 1], bad))
        mixed = noisy.copy()
        mixed[bad] = 0.0
        expected = np.zeros(len(t), bool)
        expected[bad] = True
        np.testing.assert_array_equal(intruders(mixed), expected)


def test_a_fixed_pose_published_as_fast_as_the_driver() -> None:
    """A second publisher of one pose after every driver message leaves no neighbour to
    compare with: its messages are told by their pose, scattered among the others; a robot
    holding that very pose for seconds keeps its messages."""
    from ftlog.timeline.joint_intruders import fixed_pose

    t = np.arange(0.0, 20.0, 0.002)
    q = np.stack([0.4 * np.sin(2 * np.pi * f * t + f) + 0.3 for f in (0.1, 0.3, 0.7)], 1)
    mixed = np.empty((2 * len(t), 3))
    mixed[0::2], mixed[1::2] = q, 0.0
    expected = np.zeros(len(mixed), bool)
    expected[1::2] = True
    np.testing.assert_array_equal(fixed_pose(mixed), expected)
    held = q.copy()
    held[2000:4000] = 0.0  # the robot at that pose for 4 s
    assert not fixed_pose(held).any() and not fixed_pose(q).any()
