"""Atomic outputs: the target replaced whole or left as it was."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ftlog.export import atomic
from ftlog.export.atomic import atomic_path


@pytest.mark.parametrize("old_bytes", [None, 10, 64])
def test_a_target_is_replaced_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, old_bytes: int | None
) -> None:
    """No target, a small one, one large enough to be let go on a thread: the new content,
    and no temporary file left."""
    monkeypatch.setattr(atomic, "RELEASE_ON_THREAD_BYTES", 32)
    target = tmp_path / "frames.parquet"
    if old_bytes is not None:
        target.write_bytes(b"o" * old_bytes)
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert os.listdir(tmp_path) == ["frames.parquet"]


def test_a_failed_write_leaves_the_target(tmp_path: Path) -> None:
    target = tmp_path / "events.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["events.csv"]
