"""Bad input (issue 5): never a traceback, never a hang, never a silent loss, never a write."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from tests.broken import make_corpus
from tests.conftest import ROOT, run_json_script

URDF = ROOT / "ftlog" / "data" / "ur5_ft.urdf"


def _digest(p: Path) -> str:
    h = hashlib.sha256()
    for f in sorted([p] if p.is_file() else p.rglob("*")):
        if f.is_file():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return make_corpus(ROOT / "fixtures" / "moving_6dof.mcap", tmp_path_factory.mktemp("bad"))


@pytest.mark.long
def test_corpus_runs_clean(corpus: list[Path]) -> None:
    before = {p: _digest(p) for p in corpus}
    report = run_json_script("_run_corpus.py", [str(URDF), *map(str, corpus)], timeout=1200)
    bad = [
        r
        for r in report["results"]
        if r["rc"] not in (0, 1, 3)
        or r["seconds"] > 30
        or any(not ln.startswith(("ftlog: ", "/")) for ln in r["stderr"])
    ]
    assert not bad, json.dumps(bad[:5], indent=1)
    for r in report["results"]:  # a non-zero exit always says why, on one line each
        if r["rc"] != 0:
            assert any(
                ln.startswith(("ftlog: error: ", "ftlog: warning: ")) for ln in r["stderr"]
            ), r
    assert report["maxrss"] < 1024**3
    assert {p: _digest(p) for p in corpus} == before  # inputs untouched


def test_truncated_mcap_is_salvaged(corpus: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    from ftlog.cli.main import main

    good = next(p for p in corpus if p.name == "good.mcap")
    cut = good.with_name("half.mcap")
    cut.write_bytes(good.read_bytes()[: good.stat().st_size * 2 // 3])
    rc = main(
        ["analyze", str(cut), "--urdf", str(URDF), "--out", str(cut.parent / "o"), "-q", "--no-rrd"]
    )
    err = capsys.readouterr().err
    assert rc == 3
    assert "ftlog: warning: partial: " in err and " file cut at byte " in err


def test_flipped_chunk_is_skipped_and_counted(
    corpus: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    from ftlog.cli.main import main

    for p in corpus:
        if p.name.startswith("flip_chunk_"):
            rc = main(["info", str(p)])
            out = capsys.readouterr().out
            assert rc in (0, 3)
            if rc == 3:
                assert "problem: chunk at byte" in out
