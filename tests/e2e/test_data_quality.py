"""Data-quality faults in otherwise valid sessions (issue 5): the documented warning, and a
correct analysis of the good part."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ftlog.engine.stages import analyze
from ftlog.options import AnalyzeOptions
from tests import formats
from tests.conftest import ROOT, run_json_script

SRC = ROOT / "fixtures" / "moving_6dof.mcap"
URDF = ROOT / "ftlog" / "data" / "ur5_ft.urdf"
UNTIL = 1_765_000_008_000_000_000  # two contacts
TS = formats.TS2
Msg = tuple[str, str, int, bytes]


def _edit(msgs: list[Msg], topic: str, fn: Callable[[int, object], object | None]) -> list[Msg]:
    out: list[Msg] = []
    k = 0
    for t, typ, log, data in msgs:
        if t != topic:
            out.append((t, typ, log, data))
            continue
        m = fn(k, TS.deserialize_cdr(data, typ))
        k += 1
        if m is not None:
            out.append((t, typ, log, bytes(TS.serialize_cdr(m, typ))))
    return out


def _nan(k: int, m):  # type: ignore[no-untyped-def]
    if 1000 <= k < 1050:
        m.wrench.force.x = float("nan")
    return m


def _huge(k: int, m):  # type: ignore[no-untyped-def]
    if 1000 <= k < 1050:  # finite, but their sum overflows: as good as infinite
        m.wrench.force.x = m.wrench.force.y = 1e308
    return m


def _gap(k: int, m):  # type: ignore[no-untyped-def]
    return None if 2700 <= k < 2950 else m  # 0.5 s without joint states, between contacts


def _stamps(k: int, m):  # type: ignore[no-untyped-def]
    if k % 400 == 7:  # a stamp from the past (backward), then a repeated one (duplicate)
        m.header.stamp.nanosec = max(0, m.header.stamp.nanosec - 3_000_000)
    return m


def _coarse_clock(k: int, m):  # type: ignore[no-untyped-def]
    m.header.stamp.nanosec = m.header.stamp.nanosec // 10_000_000 * 10_000_000  # a 10 ms tick
    return m


def _order(k: int, m):  # type: ignore[no-untyped-def]
    if k % 2:
        m.name = m.name[::-1]
        m.position, m.velocity = m.position[::-1].copy(), m.velocity[::-1].copy()
    return m


def _short(k: int, m):  # type: ignore[no-untyped-def]
    if k % 200 == 5:
        m.position = m.position[:5]
    return m


def _no_velocity(k: int, m):  # type: ignore[no-untyped-def]
    m.velocity = np.zeros(0)
    return m


def _mn(k: int, m):  # type: ignore[no-untyped-def]
    f, t = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z = f.x * 1000, f.y * 1000, f.z * 1000
    t.x, t.y, t.z = t.x * 1000, t.y * 1000, t.z * 1000
    return m


def _degrees(k: int, m):  # type: ignore[no-untyped-def]
    m.position = np.degrees(m.position)
    m.velocity = np.degrees(m.velocity)
    return m


CASES = {
    "nan": ("/ft_sensor/wrench", _nan, "50 samples with NaN/inf masked", 2),
    "huge": ("/ft_sensor/wrench", _huge, "50 samples with NaN/inf masked", 2),
    "gap": ("/joint_states", _gap, "1 gaps longer than 5 periods", 2),
    "stamps": ("/ft_sensor/wrench", _stamps, "stamps go backwards; samples sorted by stamp", 2),
    "order": ("/joint_states", _order, "the joint names or their order change", 2),
    "short": ("/joint_states", _short, "positions do not match their names were dropped", 2),
    "no_velocity": ("/joint_states", _no_velocity, None, 2),
    # stamps from a clock that ticks every 10 ms (runs of equal stamps; before: an internal
    # error, a division by a zero period)
    "wrench_clock": ("/ft_sensor/wrench", _coarse_clock, "(a clock that ticks every 10 ms)", 2),
    "joint_clock": ("/joint_states", _coarse_clock, "(a clock that ticks every 10 ms)", 2),
    # forces in mN and moments in N·mm: found from the predicted load, and corrected
    "mN": ("/ft_sensor/wrench", _mn, "the wrench's forces read as if in mN: divided by 1000", 2),
    "degrees": ("/joint_states", _degrees, "are the joint states in degrees?", None),
}


@pytest.fixture(scope="module")
def base() -> list[Msg]:
    return formats.load(SRC, UNTIL)


@pytest.mark.parametrize(
    # (joint states in degrees: the longest, a long end-to-end run, CI's: -m long)
    "name",
    [pytest.param(c, marks=pytest.mark.long) if c == "degrees" else c for c in sorted(CASES)],
)
def test_fault_is_reported_and_the_rest_analyzed(
    name: str, base: list[Msg], tmp_path: Path
) -> None:
    topic, fn, warning, n_found = CASES[name]
    path = formats.write_mcap(_edit(base, topic, fn), tmp_path / f"{name}.mcap")
    a = analyze(path, AnalyzeOptions(urdf=URDF))
    if warning is not None:
        assert any(warning in w for w in a.warnings), a.warnings
    if n_found is not None:
        assert len(a.localization.events) == n_found
        ref = analyze(formats.write_mcap(base, tmp_path / "ref.mcap"), AnalyzeOptions(urdf=URDF))
        for e, r in zip(a.localization.events, ref.localization.events, strict=True):
            assert e.loc.link == r.loc.link
            assert np.linalg.norm(e.loc.p_sensor - r.loc.p_sensor) < 0.003
    if name == "no_velocity":
        assert a.timeline.frames.velocity_source == "savitzky-golay"


def test_messages_recorded_twice_are_read_once(base: list[Msg], tmp_path: Path) -> None:
    """Every seventh message of both topics recorded twice (two recorders merged): read
    once, with a warning each, and analyzed as the clean session."""
    twice = [m for k, m in enumerate(base) for _ in range(2 if k % 7 == 3 else 1)]
    a = analyze(formats.write_mcap(twice, tmp_path / "twice.mcap"), AnalyzeOptions(urdf=URDF))
    ref = analyze(formats.write_mcap(base, tmp_path / "ref.mcap"), AnalyzeOptions(urdf=URDF))
    said = [w for w in a.warnings if "recorded twice" in w]
    assert len(said) == 2 and said[0].startswith("/ft_sensor/wrench: "), a.warnings
    assert said[1].startswith("/joint_states: "), a.warnings
    assert len(a.timeline.frames.t_ns) == len(ref.timeline.frames.t_ns)
    np.testing.assert_array_equal(a.compensation.external, ref.compensation.external)
    assert [e.event for e in a.localization.events] == [e.event for e in ref.localization.events]


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    msgs = formats.load(SRC, 1_765_000_001_000_000_000)
    p = formats.write_mcap(msgs, tmp_path_factory.mktemp("m") / "s.mcap", chunk_size=16 * 1024)
    return p.read_bytes()


def test_mutated_files_raise_only_ftlog_errors(small: bytes, tmp_path: Path) -> None:
    """Hypothesis mutates a valid file (bytes flipped, cut, spliced) 150 times; the readers
    raise nothing but ftlog's errors, no read takes over 20 s, and the process stays under
    1 GiB with its address space capped at 3 GiB."""
    seed = tmp_path / "valid.mcap"
    seed.write_bytes(small)
    report = run_json_script("_run_mutations.py", [str(seed), "150"], timeout=900)
    assert report["examples"] >= 100
    assert report["failures"] == []
    assert report["maxrss"] < 1024**3
