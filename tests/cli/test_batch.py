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

from ftlog.cli.main import build_parser, main
from ftlog.fleet import batch_options, read_manifest, run_batch
from ftlog.option_schema import namespace_values, settings
from tests.conftest import ROOT

OPTS = {"rrd": False, "detection": {}}


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fleet_in")
    for p in sorted((ROOT / "fixtures").glob("paper_exp2_p0[1-6].mcap")):
        shutil.copy(p, d)
    return d


def _strip(summaries: list[dict]) -> str:  # type: ignore[type-arg]
    """The summaries less their timings, as JSON (a session with no localized contact has a
    NaN median, which is equal to itself only so)."""
    rows = [{k: v for k, v in s.items() if k not in ("seconds", "out")} for s in summaries]
    return json.dumps(rows, sort_keys=True)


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
    """Processes started by the batch ``parent`` that outlive it, re-parented to init: its
    forked workers (the batch's command line), or multiprocessing's helpers (fork server,
    resource tracker) and their children."""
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
        ours = b"multiprocessing" in cmd or b"ftlog.cli.main" in cmd  # forked workers: ours
        if ours and ppid == 1 and int(d.name) > parent:
            found.append(int(d.name))
    return found


def test_the_batch_process_forks_its_workers_only_when_single_threaded() -> None:
    code = "import ftlog.fleet as f, ftlog.cli.main; print(f._start_method())"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == ("fork" if sys.platform == "linux" else "spawn")
    if sys.platform == "linux":  # this process has imported numpy and polars: threads
        from ftlog.fleet import _start_method

        assert _start_method() == "forkserver"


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
    manifest = out / "manifest.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline:
        if len(read_manifest(manifest)) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # its workers notice and end (else they would wait forever, and the fork server with them)
    deadline = time.time() + 10
    while _orphans(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _orphans(proc.pid)
    done = set(read_manifest(manifest))
    assert 2 <= len(done) < 6
    args = build_parser().parse_args(["batch", str(sessions), "--out", str(out), "--no-rrd"])
    opts = batch_options(settings(namespace_values(args)), rrd=False)
    res = run_batch([sessions], out, opts, jobs=1)
    assert set(res.skipped) == done
    assert set(res.ran) == {p.stem for p in sessions.glob("*.mcap")} - done
    assert not list(out.rglob(".*.tmp"))  # the kill left no half-written output
    lines = manifest.read_text().splitlines()  # compacted: one line per session
    assert sorted(json.loads(x)["stem"] for x in lines) == sorted(
        p.stem for p in sessions.glob("*")
    )


def test_manifest_journal_tolerates_a_partial_line(sessions: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    first = run_batch([sessions], out, OPTS, jobs=1)
    journal = out / "manifest.jsonl"
    entries = read_manifest(journal)
    assert set(entries) == set(first.ran) and len(first.ran) == 6
    assert all(e["summary"]["status"] == "ok" and len(e["sha256"]) == 64 for e in entries.values())
    schema = json.loads((ROOT / "schemas" / "manifest.json").read_text())
    for e in entries.values():  # every line as schemas/manifest.json documents it
        assert set(schema["required"]) <= set(e) <= set(schema["properties"])
    # a kill in the middle of an append: the partial line is not an entry, the rest is intact
    victim = first.ran[0]
    with open(journal, "a") as fh:
        fh.write(json.dumps({**entries[victim], "version": "0"})[:40])
    assert read_manifest(journal) == entries
    again = run_batch([sessions], out, OPTS, jobs=1)
    assert again.ran == [] and len(again.skipped) == 6
    # a changed session is redone, and its newer line wins
    shutil.copy(sessions / f"{victim}.mcap", tmp_path / "changed.mcap")
    with open(tmp_path / "changed.mcap", "ab") as fh:
        fh.write(b"\0")  # trailing bytes: another content hash
    src = tmp_path / "in2"
    shutil.copytree(sessions, src)
    shutil.copy(tmp_path / "changed.mcap", src / f"{victim}.mcap")
    third = run_batch([src], out, OPTS, jobs=1)
    assert third.ran == [victim]
    assert read_manifest(journal)[victim]["sha256"] != entries[victim]["sha256"]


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
    opts = batch_options(settings(namespace_values(args)), rrd=False)
    res = run_batch([bad], tmp_path / "o", opts, jobs=1)
    assert len(res.skipped) == 6 and res.ran == ["broken"]


def _summary(name: str, robot: str, contacts: list[dict], **kw: object) -> dict:  # type: ignore[type-arg]
    return {
        "session": name,
        "status": "ok",
        "robot": robot,
        "sensor": "ft",
        "duration_s": 12.5,
        "events": len(contacts),
        "localized": len(contacts),
        "residual_rms_n": 0.1234567891,
        "residual_rms_nm": float("nan"),
        "found": len(contacts),
        "false_events": 0,
        "median_pos_err_m": None,
        "median_force_pct": 3.0,
        "warnings": ["one"],
        "contacts": contacts,
        **kw,
    }


def test_fleet_report_tables_and_omega(tmp_path: Path) -> None:
    import numpy as np
    import polars as pl

    from ftlog.export.fleet import FLEET_COLUMNS, write_fleet_report

    rng = np.random.default_rng(3)
    contacts = [
        {
            "link": ("upper_arm", "forearm")[k % 2],
            "found": True,
            "link_ok": True,
            "force_n": 30.0 + k,
            "distance_m": 0.5,
            "dp_m": [float(x) for x in rng.normal(0, 0.004, 3)],
            "pos_pct": float(rng.uniform(0, 5)),
        }
        for k in range(8)
    ]
    for c in contacts:
        c["pos_err_m"] = float(np.linalg.norm(c["dp_m"]))
    summaries = [
        _summary("a, with comma.mcap", "ur5", contacts[:5]),
        _summary("b.mcap", "panda", contacts[5:]),
        {"session": "c.mcap", "status": "error", "error": 'bad "header"'},
    ]
    write_fleet_report(summaries, tmp_path)
    df = pl.read_csv(tmp_path / "fleet.csv")
    assert tuple(df.columns) == FLEET_COLUMNS
    assert df["session"].to_list() == ["a, with comma.mcap", "b.mcap", "c.mcap"]
    assert df["residual_rms_n"].to_list()[:2] == [0.123457, 0.123457]
    assert df["warnings"].to_list() == [1, 1, 0]
    assert df["error"].to_list() == [None, None, 'bad "header"']
    assert df["median_pos_err_m"].null_count() == 3 and np.isnan(df["residual_rms_nm"][0])
    md = (tmp_path / "fleet.md").read_text()
    assert "3 sessions (2 analyzed, 1 failed), 8 events" in md
    # ω is the sample variance of the per-axis errors in mm² (numpy's, not ours)
    for link in ("upper_arm", "forearm"):
        dp = np.array([c["dp_m"] for c in contacts if c["link"] == link]) * 1e3
        row = next(r for r in md.splitlines() if r.startswith(f"| {link} |"))
        cells = row.strip("| ").split(" | ")
        assert int(cells[1]) == len(dp)
        for axis in range(3):
            assert float(cells[2 + axis]) == pytest.approx(np.var(dp[:, axis], ddof=1), rel=1e-3)
    assert "## Failed sessions" in md and '- `c.mcap`: bad "header"' in md
