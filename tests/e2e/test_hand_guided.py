"""People holding the robot (issue 35, point 4): a UR5 a hand guides by its last link for 70 %
of a 60 s session (6–15 N, slowly varying), with 16 pushes of 12–25 N between the holds,
analyzed from the CLI at two rates (1 kHz wrench / 500 Hz joints with velocities, 100 Hz /
79 Hz from positions alone), whole and in blocks: every push found, every hold one event, no
false event, and no warning that the model leaves the hand's wrench unexplained."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.sim.scenarios import run_scenario

CASES = {
    "w1k_s16": {"seed": 16, "duration_s": 60.0},
    "w100_j79_novel_s18": {
        "seed": 18,
        "duration_s": 60.0,
        "wrench_hz": 100.0,
        "joint_hz": 79.0,
        "joint_velocities": False,
    },
}


@pytest.fixture(scope="module")
def analyzed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Each case simulated once and analyzed whole (exit code, events, errors)."""
    tmp = tmp_path_factory.mktemp("hand")
    out: dict[str, Any] = {}
    for name, sim in CASES.items():
        session = tmp / f"{name}.mcap"
        run_scenario("hand-guided", session, **sim)
        rc = main(["analyze", str(session), "--out", str(tmp / name), "--no-rrd", "-q"])
        out[name] = (
            rc,
            pl.read_csv(tmp / name / "events.csv"),
            pl.read_csv(tmp / name / "errors.csv"),
            session,
        )
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_the_guided_pushes_and_holds_are_found_without_false_events(
    analyzed: dict[str, Any], name: str
) -> None:
    rc, events, errors, session = analyzed[name]
    assert rc == 0  # the hand is not taken for the model's error (no far-residual warning)
    assert errors["detected"].all(), errors.filter(~pl.col("detected"))
    false = set(events["event_id"]) - set(errors["event_id"].drop_nulls())
    assert not false, f"false events {sorted(false)}"
    # the three holds (7 s each) are one event each: the events lasting seconds
    long = events.filter(pl.col("duration_s") > 5.0)
    assert len(long) == 3, long
    assert (long["duration_s"] > 6.5).all()
    assert len(events) == len(errors) == 19
    # report.md gives each hold's force profile: ten means of |F| over its time, within the
    # hand's 6–15 N (its force varies slowly; the pushes are shorter than 2 s)
    report = (session.parent / name / "report.md").read_text(encoding="utf-8")
    section = report.split("### Long contacts", 1)[1].split("\n#", 1)[0]
    rows = [r for r in section.splitlines() if r.startswith("| ") and r[2].isdigit()]
    assert [int(r.split("|")[1]) for r in rows] == sorted(long["event_id"].to_list())
    for r in rows:
        profile = [float(x) for x in r.split("|")[6].split()]
        assert len(profile) == 10 and min(profile) >= 4.0 and max(profile) <= 18.0, r


def test_in_blocks_as_whole(analyzed: dict[str, Any], tmp_path: Path) -> None:
    _, events, _, session = analyzed["w1k_s16"]
    out = tmp_path / "blk"
    rc = main(
        ["analyze", str(session), "--out", str(out), "--no-rrd", "-q", "--block-seconds", "20"]
    )
    assert rc == 0
    blk = pl.read_csv(out / "events.csv")
    assert blk.select("t_start_ns", "t_end_ns").equals(events.select("t_start_ns", "t_end_ns"))
