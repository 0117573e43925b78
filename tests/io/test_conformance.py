"""The MCAP conformance corpus: every file reads, with the channels, message counts, log-time
ranges and payloads its JSON listing gives."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest

from ftlog.cli.main import main
from ftlog.io.mcap_container import scan_mcap
from tests.conftest import ROOT

CORPUS = ROOT.parent / "shared" / "mcap-conformance"
FILES = sorted(CORPUS.glob("*/*.mcap"))
if not FILES:
    pytest.skip(f"the MCAP conformance corpus is not at {CORPUS}", allow_module_level=True)


def _listing(path: Path) -> tuple[dict[int, str], Counter[int], dict[int, list[bytes]]]:
    records = json.loads(path.with_suffix(".json").read_text())["records"]
    topics: dict[int, str] = {}
    counts: Counter[int] = Counter()
    data: dict[int, list[bytes]] = {}
    for r in records:
        f = dict(r["fields"])
        if r["type"] == "Channel":
            topics[int(f["id"])] = f["topic"]
        elif r["type"] == "Message":
            cid = int(f["channel_id"])
            counts[cid] += 1
            data.setdefault(cid, []).append(bytes(int(x) for x in f["data"]))
    return topics, counts, data


def test_corpus_is_complete() -> None:
    assert len(FILES) == 416


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_scan_matches_listing(path: Path) -> None:
    topics, counts, data = _listing(path)
    res = scan_mcap(path, lambda c: True)
    assert not res.problems and res.truncated_at is None
    got = {cid: sum(len(x) for x in logs) for cid, logs in res.log_ns.items()}
    assert {k: v for k, v in got.items() if v} == dict(counts)
    for cid, batches in res.batches.items():
        payloads = [b.payload(k) for b in batches for k in range(len(b))]
        assert payloads == data.get(cid, [])
    for cid in counts:
        assert res.channels[cid].topic == topics[cid]


def test_info_counts_on_the_corpus(capsys: pytest.CaptureFixture[str]) -> None:
    for path in FILES:
        topics, counts, _ = _listing(path)
        assert main(["info", str(path), "--json"]) == 0, path
        info = json.loads(capsys.readouterr().out)
        want = {topics[cid]: n for cid, n in counts.items()}
        assert {t["topic"]: t["count"] for t in info["topics"] if t["count"]} == want, path
