"""The same session in every format gives the same frame table and the same events."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest
from mcap.writer import CompressionType

from ftlog.cli.main import main
from ftlog.engine.stages import analyze
from ftlog.options import AnalyzeOptions
from tests import formats
from tests.conftest import ROOT

SRC = ROOT / "fixtures" / "moving_6dof.mcap"
URDF = ROOT / "ftlog" / "data" / "ur5_ft.urdf"
UNTIL = 1_765_000_008_000_000_000  # the first 8 s: two contacts
EXPECTED_COUNTS: dict[str, int] = {}


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("formats")
    msgs = formats.load(SRC, UNTIL)
    for topic, *_ in msgs:
        EXPECTED_COUNTS[topic] = EXPECTED_COUNTS.get(topic, 0) + 1
    out = {
        "mcap-zstd": formats.write_mcap(msgs, d / "zstd.mcap"),
        "mcap-lz4": formats.write_mcap(msgs, d / "lz4.mcap", compression=CompressionType.LZ4),
        "mcap-none": formats.write_mcap(msgs, d / "none.mcap", compression=CompressionType.NONE),
        "mcap-unchunked": formats.write_mcap(msgs, d / "flat.mcap", chunked=False),
        "mcap-no-index-no-summary": formats.write_mcap(
            msgs, d / "bare.mcap", indexes=False, summary=False
        ),
        "mcap-ros1": formats.write_mcap(msgs, d / "ros1.mcap", ros1=True),
        "bag-plain": formats.write_rosbag1(msgs, d / "plain.bag", ""),
        "bag-bz2": formats.write_rosbag1(msgs, d / "bz2.bag", "bz2"),
        "bag-lz4": formats.write_rosbag1(msgs, d / "lz4.bag", "lz4"),
        "ros2-sqlite3": formats.write_rosbag2(msgs, d / "sq", "sqlite3"),
        "ros2-mcap": formats.write_rosbag2(msgs, d / "mc", "mcap"),
        "ros2-sqlite3-3-files": formats.write_rosbag2(msgs, d / "sq3", "sqlite3", files=3),
    }
    return out


@pytest.fixture(scope="module")
def reference(sessions: dict[str, Path]) -> tuple[pl.DataFrame, list[tuple[int, str | None]]]:
    """The analysis of the session as mcap's own writer wrote it (zstd, chunked, indexed)."""
    return _analyze(sessions["mcap-zstd"])


def _analyze(path: Path) -> tuple[pl.DataFrame, list[tuple[int, str | None]]]:
    a = analyze(path, AnalyzeOptions(urdf=URDF))
    frames = a.timeline.frames.to_polars()
    return frames, [(e.t_peak_ns, e.loc.link) for e in a.localization.events]


@pytest.mark.parametrize(
    "name",
    [
        "mcap-zstd",
        "mcap-lz4",
        "mcap-none",
        "mcap-unchunked",
        "mcap-no-index-no-summary",
        "mcap-ros1",
        "bag-plain",
        "bag-bz2",
        "bag-lz4",
        "ros2-sqlite3",
        "ros2-mcap",
        "ros2-sqlite3-3-files",
    ],
)
def test_same_frames_and_events(name: str, sessions: dict[str, Path], reference) -> None:  # type: ignore[no-untyped-def]
    frames, events = _analyze(sessions[name])
    ref_frames, ref_events = reference
    assert frames.columns == ref_frames.columns
    for c in frames.columns:
        np.testing.assert_array_equal(frames[c].to_numpy(), ref_frames[c].to_numpy(), err_msg=c)
    assert events == ref_events and len(events) == 2


def test_info_on_every_format(
    sessions: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    for name, path in sessions.items():
        assert main(["info", str(path), "--json"]) == 0, name
        info = json.loads(capsys.readouterr().out)
        counts = {t["topic"]: t["count"] for t in info["topics"]}
        assert counts == EXPECTED_COUNTS, name
