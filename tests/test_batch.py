"""ftlog batch (issue 7): one code path for the local pool and Dask, resumable, robust."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ftlog.cli.main import _options, build_parser, main
from ftlog.fleet import run_batch

from .conftest import ROOT

OPTS = {"rrd": False, "detection": {}}


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fleet_in")
    for p in sorted((ROOT / "fixtures").glob("paper_exp2_p0[1-6].mcap")):
        shutil.copy(p, d)
    return d


def _strip(summaries: list[dict]) -> list[dict]:  # type: ignore[type-arg]
    return [{k: v for k, v in s.items() if k not in ("seconds", "out")} for s in summaries]


def test_dask_local_cluster_gives_the_local_pool_results(sessions: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    local = run_batch([sessions], tmp_path / "local", OPTS, jobs=2)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        dask = run_batch([sessions], tmp_path / "dask", OPTS, client=client)
    assert len(local.ran) == len(dask.ran) == 6
    assert _strip(local.summaries) == _strip(dask.summaries)
    assert (tmp_path / "dask" / "fleet.csv").read_text() == (
        tmp_path / "local" / "fleet.csv"
    ).read_text().replace(str(tmp_path / "local"), str(tmp_path / "dask"))


def _orphans(parent: int) -> list[int]:
    """Processes started by the batch ``parent`` that outlive it: multiprocessing's helpers
    (fork server, resource tracker) re-parented to init, and their children."""
    if not Path("/proc").is_dir():
        return []
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ")
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if b"multiprocessing" in cmd and ppid == 1 and int(d.name) > parent:
            found.append(int(d.name))
    return found


def test_killed_batch_redoes_only_the_unfinished(sessions: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ftlog.cli.main",
            "batch",
            str(sessions),
            "--out",
            str(out),
            "--jobs",
            "1",
            "--no-rrd",
            "-q",
        ],
        cwd=ROOT,
    )
    manifest = out / "manifest.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        if manifest.exists() and len(json.loads(manifest.read_text())) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # its workers notice and end (else they would wait forever, and the fork server with them)
    deadline = time.time() + 10
    while _orphans(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _orphans(proc.pid)
    done = set(json.loads(manifest.read_text()))
    assert 2 <= len(done) < 6
    args = build_parser().parse_args(["batch", str(sessions), "--out", str(out), "--no-rrd"])
    res = run_batch([sessions], out, {**_options(args), "rrd": False}, jobs=1)
    assert set(res.skipped) == done
    assert set(res.ran) == {p.stem for p in sessions.glob("*.mcap")} - done
    assert not list(out.rglob(".*.tmp"))  # the kill left no half-written output


def test_a_failing_session_does_not_stop_the_batch(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "in"
    shutil.copytree(sessions, bad)
    (bad / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 50)
    rc = main(["batch", str(bad), "--out", str(tmp_path / "o"), "--jobs", "2", "--no-rrd", "-q"])
    assert rc == 3
    err = capsys.readouterr().err
    assert f"ftlog: warning: {bad / 'broken.mcap'}: " in err
    fleet = (tmp_path / "o" / "fleet.md").read_text()
    assert "## Failed sessions" in fleet and "7 sessions (6 analyzed, 1 failed)" in fleet
    # a rerun skips the six, retries the broken one
    args = build_parser().parse_args(["batch", str(bad), "--out", "x", "--no-rrd"])
    res = run_batch([bad], tmp_path / "o", {**_options(args), "rrd": False}, jobs=1)
    assert len(res.skipped) == 6 and res.ran == ["broken"]
