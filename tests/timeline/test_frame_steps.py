"""The steps of the frame building (:mod:`ftlog.timeline.joint_lines`,
:mod:`ftlog.timeline.resample`) and the keywords :func:`build_frames` gained with them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ftlog.io.recording import JointStream, Recording
from ftlog.io.session import read_session
from ftlog.timeline.frames import FramePlan, Frames, FrameSettings, build_frames
from ftlog.timeline.joint_lines import TimeLine, find_gaps, split_time_lines
from ftlog.timeline.resample import uniform_grid

MOVING = Path(__file__).parents[2] / "fixtures" / "moving_6dof.mcap"


@pytest.fixture(scope="module")
def moving() -> Recording:
    return read_session(MOVING)


def _assert_same(a: Frames, b: Frames) -> None:
    """Every field of two frame tables equal: arrays bit for bit (NaN where NaN)."""
    for f in dataclasses.fields(Frames):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f.name
        elif f.name == "accel":
            # (a fixed window's predicted error is NaN: by repr, whose floats round-trip)
            assert repr(x.joints) == repr(y.joints)
            assert x.mode == y.mode and x.still_s == y.still_s
            assert np.array_equal(x.kinks_ns, y.kinks_ns)
            assert x.steps_ns.keys() == y.steps_ns.keys()
            assert all(np.array_equal(x.steps_ns[k], y.steps_ns[k]) for k in x.steps_ns)
        else:
            assert x == y, f.name


def _gapped(js: JointStream, at_s: float, length_s: float) -> JointStream:
    """``js`` without its messages within ``length_s`` seconds after ``at_s`` from its start."""
    t0 = int(js.t_ns[0])
    lo, hi = t0 + int(at_s * 1e9), t0 + int((at_s + length_s) * 1e9)
    keep = (js.t_ns < lo) | (js.t_ns > hi)
    return dataclasses.replace(
        js, t_ns=js.t_ns[keep], position=js.position[keep], velocity=js.velocity[keep]
    )


@pytest.mark.parametrize("shift_ns", [3_000_000, -41_700_000])
def test_a_joint_clock_shift_is_the_stamps_shifted_by_hand(
    moving: Recording, shift_ns: int
) -> None:
    """``joint_shift_ns``: the frame table (every array, its warnings, in order) of the
    joints' stamps shifted by the caller, and the stream passed in left as it was; with a
    gap, and shifts that leave wrench samples before or after the joints."""
    js = _gapped(moving.joints, 9.0, 0.4)
    names = list(js.names)
    stamps = js.t_ns.copy()
    by_hand: list[str] = []
    ref = build_frames(
        moving.wrench, dataclasses.replace(js, t_ns=js.t_ns - shift_ns), names, warnings=by_hand
    )
    warned: list[str] = []
    got = build_frames(moving.wrench, js, names, warnings=warned, joint_shift_ns=shift_ns)
    _assert_same(ref, got)
    assert warned == by_hand and len(warned) == 2  # the gap, the samples outside
    assert np.array_equal(js.t_ns, stamps)


def test_the_settings_as_one_or_one_by_one(moving: Recording) -> None:
    """``settings`` gives the frame table its parts give, and not together with them."""
    names = list(moving.joints.names)
    cfg = FrameSettings(gap_periods=3.0, accel_window_s=0.08, accel_order=5)
    ref = build_frames(moving.wrench, moving.joints, names, 3.0, 0.08, accel_order=5)
    _assert_same(ref, build_frames(moving.wrench, moving.joints, names, settings=cfg))
    assert ref.accel.mode == cfg.mode == "fixed" and FrameSettings().mode == "auto"
    with pytest.raises(TypeError, match="not both"):
        build_frames(moving.wrench, moving.joints, names, 3.0, settings=cfg)


def test_joints_of_two_drivers_on_one_topic_are_two_time_lines() -> None:
    """Joints a second driver publishes on the same topic (at its own rate, NaN in the
    other's messages) are a time line of their own, with their own messages only; the
    model's column order is kept in each."""
    t1 = np.arange(0, 2_000_000_000, 2_000_000, dtype=np.int64)
    t2 = np.arange(700_000, 2_000_000_000, 8_000_000, dtype=np.int64)
    t = np.concatenate([t1, t2])
    o = np.argsort(t, kind="stable")
    q = np.full((len(t), 3), np.nan)
    q[: len(t1), [0, 2]] = np.stack([np.sin(t1 * 1e-9), np.cos(t1 * 1e-9)], 1)
    q[len(t1) :, 1] = t2 * 1e-9
    js = JointStream("/js", t[o], ["a", "b", "c"], q[o], np.full_like(q, np.nan))
    lines = split_time_lines(js.t_ns, js, ["c", "b", "a"], [0, 1, 2])
    assert [(ln.names, ln.cols) for ln in lines] == [(["c", "a"], [0, 2]), (["b"], [1])]
    assert np.array_equal(lines[0].t, t1) and np.array_equal(lines[1].t, t2)
    assert np.array_equal(lines[1].q[:, 0], t2 * 1e-9)
    assert np.array_equal(lines[0].q, np.stack([np.cos(t1 * 1e-9), np.sin(t1 * 1e-9)], 1))
    assert not any(ln.message_velocity for ln in lines)
    assert [ln.n_messages for ln in lines] == [len(t1), len(t2)]


def test_the_uniform_grid_is_every_instant_of_the_anchors_within_the_samples() -> None:
    """``uniform_grid``: exactly the instants ``anchor + k·period`` (k ≥ 0) in
    ``[ts[0], ts[-1]]``, against counting them one by one (periods with half a ns, exact
    in float64), for anchors before, at and after the first sample."""
    rng = np.random.default_rng(2)
    for _ in range(300):
        period = float(rng.integers(1_000_000, 13_000_000)) + 0.5 * rng.integers(0, 2)
        t0 = int(rng.integers(1_000_000_000, 2_000_000_000))
        ts = np.sort(t0 + rng.integers(0, 40 * int(period), 30)).astype(np.int64)
        anchor = int(ts[0]) - int(rng.choice([0, 1, int(period) // 3, 7 * int(period) + 11]))
        ks = np.arange(0, 200)
        every = anchor + ks * period
        want = every[(every >= ts[0]) & (every <= ts[-1])]
        np.testing.assert_array_equal(uniform_grid(ts, anchor, period), want)
    assert len(uniform_grid(np.array([10, 11], np.int64), 0, 100.0)) == 0


def test_a_blocks_grid_is_the_sessions_own() -> None:
    """``find_gaps`` with a plan, over the blocks of a long session (a margin either side,
    jittered stamps): each block's segments start their grid where the session's segment
    does, also after a gap between two blocks and one inside a block, so that a block's
    grid instants are the session's."""
    period = 2_000_000.0
    rng = np.random.default_rng(1)
    t = np.arange(0, 20_000_000_000, int(period), dtype=np.int64)
    t += rng.integers(-100_000, 100_000, len(t))
    t = t[(t < 5_900_000_000) | (t > 6_200_000_000)]  # where the third block starts
    t = t[(t < 12_400_000_000) | (t > 12_500_000_000)]  # inside the fourth

    def line(ts: np.ndarray) -> TimeLine:
        q = np.zeros((len(ts), 1))
        out = TimeLine("/js", ["a"], [0], ts, q, q)
        out.period_ns = period
        return out

    whole = line(t)
    assert len(find_gaps(whole, 5.0, None)) == 1 and len(whole.segments) == 3
    plan = FramePlan({}, {("a",): period})
    margin, length = 1_000_000_000, 3_500_000_000
    for start in range(0, 20_000_000_000, length):
        part = line(t[(t >= start - margin) & (t < start + length + margin)])
        plan.next_from_ns = start + length - margin
        find_gaps(part, 5.0, plan)
        for (i, j), anchor in zip(part.segments, part.anchors_ns, strict=True):
            (k,) = [k for k, (a, b) in enumerate(whole.segments) if t[a] <= part.t[i] < t[b - 1]]
            a, b = whole.segments[k]
            assert anchor == whole.anchors_ns[k], (start, i)
            own = uniform_grid(t[a:b], whole.anchors_ns[k], period)
            assert np.isin(uniform_grid(part.t[i:j], anchor, period), own).all()
