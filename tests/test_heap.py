"""The heap policy chosen per session size (ftlog.heap)."""

from __future__ import annotations

import os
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


ARENAS = """
import ctypes, os, sys, tempfile, threading
from ftlog.heap import tune_heap
if sys.argv[1] == "tuned":
    tune_heap(1000)
held = []
def work():
    held.append(bytearray(1 << 16))  # malloc'ed by this thread
threads = [threading.Thread(target=work) for _ in range(3)]
for t in threads:
    t.start()
for t in threads:
    t.join()
libc = ctypes.CDLL("libc.so.6")
libc.fopen.restype = ctypes.c_void_p
path = os.path.join(tempfile.mkdtemp(), "info.xml")
fp = libc.fopen(path.encode(), b"w")
libc.malloc_info(0, ctypes.c_void_p(fp))
libc.fclose(ctypes.c_void_p(fp))
print(open(path).read().count("<heap nr="))
"""


@pytest.mark.skipif(sys.platform != "linux", reason="glibc's mallopt and malloc_info")
def test_threads_share_one_arena_after_tune_heap() -> None:
    """Each thread that allocates gets a glibc arena of its own unless the policy bounds
    them; the block, writer and reader threads' freed arrays then stay in theirs."""
    import subprocess

    def arenas(mode: str) -> int:
        env = {k: v for k, v in os.environ.items() if k != "MALLOC_ARENA_MAX"}
        out = subprocess.run(
            [sys.executable, "-c", ARENAS, mode],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        )
        return int(out.stdout)

    assert arenas("tuned") == 1
    assert arenas("system") > 1  # (the test's premise: threads do get arenas of their own)
