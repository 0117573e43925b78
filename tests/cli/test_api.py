"""The Python API (#16): the CLI's work as functions, the README's example, the figures."""

from __future__ import annotations

import re
from pathlib import Path

import polars as pl
import pytest

import ftlog
from ftlog.cli.main import main
from ftlog.errors import FtlogError
from tests._fresh import modules_after_analyze

ROOT = Path(__file__).parents[2]
MOVING = ROOT / "fixtures" / "moving_6dof.mcap"


def test_api_events_equal_the_cli_events_csv(tmp_path: Path) -> None:
    a = ftlog.analyze(MOVING)
    assert main(["analyze", str(MOVING), "--out", str(tmp_path), "--no-rrd", "-q"]) == 0
    csv = pl.read_csv(tmp_path / "events.csv", schema=a.events.schema)
    assert a.events.columns == csv.columns
    for c in a.events.columns:
        x, y = a.events[c], csv[c]
        if x.dtype == pl.Float64:
            assert ((x - y).abs().fill_null(0.0) <= 1e-8 * (1 + x.abs().fill_null(0.0))).all(), c
            assert (x.is_null() == y.is_null()).all(), c
        else:
            assert x.to_list() == y.to_list(), c
    errors = a.errors
    assert errors is not None
    assert errors.columns == pl.read_csv(tmp_path / "errors.csv").columns


def test_api_save_writes_what_the_cli_writes(tmp_path: Path) -> None:
    a = ftlog.analyze(MOVING)
    written = sorted(p.name for p in a.save(tmp_path / "api", rrd=False))
    main(["analyze", str(MOVING), "--out", str(tmp_path / "cli"), "--no-rrd", "-q"])
    assert written == sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert (tmp_path / "api" / "events.csv").read_text() == (
        tmp_path / "cli" / "events.csv"
    ).read_text()


def test_api_bad_input_is_an_ftlog_error(tmp_path: Path) -> None:
    (tmp_path / "x.mcap").write_bytes(b"not a recording")
    with pytest.raises(FtlogError, match=r"x\.mcap: is "):
        ftlog.analyze(tmp_path / "x.mcap")
    with pytest.raises(FtlogError, match="unknown option"):
        ftlog.analyze(MOVING, no_such_option=1)


def test_api_read_gives_the_frame_table() -> None:
    s = ftlog.read(MOVING)
    assert s.robot is not None and s.robot.sensor == "ft_sensor"
    assert {"t_ns", "fx_n", "q_elbow_joint", "ddq_elbow_joint", "valid"} <= set(s.frames.columns)


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"## Python API.*?```python\n(.*?)```", text, re.S)
    assert m is not None, "the README has a Python API example"
    return m.group(1)


def test_the_readme_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    code = _readme_example().replace("reports/moving_6dof_api", str(tmp_path / "out"))
    exec(compile(code, "README.md", "exec"), {})  # our own README
    assert (tmp_path / "out" / "events.csv").exists()
    assert (tmp_path / "out" / "force.png").exists()


def test_figures_are_written_and_referenced(tmp_path: Path) -> None:
    rc = main(["analyze", str(MOVING), "--out", str(tmp_path), "--no-rrd", "--figures", "-q"])
    assert rc == 0
    report = (tmp_path / "report.md").read_text()
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert refs == ["force.png", "events.png", "points.png", "residual.png", "errors.png"]
    for r in refs:
        data = (tmp_path / r).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_without_figures_matplotlib_is_not_imported(tmp_path: Path) -> None:
    assert modules_after_analyze(MOVING, tmp_path, "--no-rrd", prefix="matplotlib") == []
