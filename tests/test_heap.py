"""The heap policy chosen per session size (ftlog.heap)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from ftlog.heap import BOUNDED_FROM_BYTES, policy_for, session_bytes, tune_heap


def test_policy_switches_at_the_bound() -> None:
    assert policy_for(0) == "fast"
    assert policy_for(BOUNDED_FROM_BYTES - 1) == "fast"
    assert policy_for(BOUNDED_FROM_BYTES) == "bounded"


def test_session_bytes_of_files_folders_and_missing(tmp_path: Path) -> None:
    (tmp_path / "a.mcap").write_bytes(b"x" * 10)
    bag = tmp_path / "bag"
    (bag / "sub").mkdir(parents=True)
    (bag / "metadata.yaml").write_bytes(b"y" * 7)
    (bag / "sub" / "bag_0.db3").write_bytes(b"z" * 8)
    assert session_bytes([tmp_path / "a.mcap"]) == 10
    assert session_bytes([bag, tmp_path / "a.mcap"]) == 15
    assert session_bytes([tmp_path / "missing.mcap"]) == 0
    assert session_bytes([]) == 0


@pytest.mark.skipif(sys.platform != "linux", reason="glibc's mallopt")
def test_tune_heap_sets_the_policy(monkeypatch: pytest.MonkeyPatch) -> None:
    assert tune_heap(BOUNDED_FROM_BYTES) == "bounded"
    assert tune_heap(1000) == "fast"
    monkeypatch.setenv("FTLOG_HEAP", "system")
    assert tune_heap(1000) == "system"
