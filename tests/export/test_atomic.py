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


def test_a_killed_runs_temporary_file_goes_with_the_next_write(tmp_path: Path) -> None:
    """A run killed mid-write (SIGKILL: no cleanup) leaves its temporary file; the next
    write of the same target removes it, and leaves other files' alone."""
    (tmp_path / ".events.csv.k1ll3d.tmp").write_text("half")
    (tmp_path / ".report.md.other.tmp").write_text("another target's")
    with atomic_path(tmp_path / "events.csv") as tmp:
        tmp.write_text("new")
    assert sorted(os.listdir(tmp_path)) == [".report.md.other.tmp", "events.csv"]


def test_a_failed_write_leaves_the_target(tmp_path: Path) -> None:
    target = tmp_path / "events.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["events.csv"]


def test_the_frame_tables_row_groups_carry_the_statistics_readers_select_by(
    tmp_path: Path,
) -> None:
    """Row groups of 3 frames: their time ranges (a reader's filter on t_ns skips the
    others) and no forces' (a range of noise selects nothing)."""
    import numpy as np
    import pyarrow.parquet as pq

    from ftlog.export.tables import write_columns_parquet

    cols = {
        "t_ns": np.arange(7, dtype=np.int64) * 1_000_000,
        "fx_n": np.linspace(-1.0, 1.0, 7),
        "valid": np.ones(7, bool),
        "in_contact": np.arange(7) > 4,
    }
    cols["fx_n"][1] = np.nan  # a value that is not there: NaN, not null
    write_columns_parquet(cols, tmp_path / "frames.parquet", rows=3)
    meta = pq.ParquetFile(tmp_path / "frames.parquet").metadata
    # every column required (schemas/frame_table.json): no definition levels to encode
    assert not any(f.nullable for f in pq.read_schema(tmp_path / "frames.parquet"))
    assert meta.num_row_groups == 3
    last = meta.row_group(2)
    names = [last.column(i).path_in_schema for i in range(last.num_columns)]
    stats = {n: last.column(i).statistics for i, n in enumerate(names)}
    assert (stats["t_ns"].min, stats["t_ns"].max) == (6_000_000, 6_000_000)
    assert stats["in_contact"].has_min_max and stats["in_contact"].min
    assert stats["fx_n"] is None or not stats["fx_n"].has_min_max
    back = pq.read_table(tmp_path / "frames.parquet")["fx_n"].to_numpy()
    np.testing.assert_array_equal(back, cols["fx_n"])  # (NaN equal to NaN)
