"""Tell a file's type from its first bytes."""

from __future__ import annotations

from pathlib import Path

from ftlog.errors import ReaderError

__all__ = ["MCAP_MAGIC", "sniff"]

MCAP_MAGIC = b"\x89MCAP0\r\n"

_KINDS = (
    (MCAP_MAGIC, "mcap"),
    (b"#ROSBAG V2.0", "a ROS 1 bag"),
    (b"SQLite format 3\x00", "an SQLite database"),
    (b"PK\x03\x04", "a zip archive"),
    (b"\x1f\x8b", "a gzip file"),
    (b"\x28\xb5\x2f\xfd", "a zstd-compressed file"),
    (b"PAR1", "a parquet file"),
    (b"<?xml", "an XML file"),
    (b"<robot", "a URDF"),
)


def sniff(path: str | Path) -> str:
    """``"mcap"``, ``"a ROS 1 bag"``, ``"a ROS 2 bag folder"``, or a phrase naming what the
    file is (``"an SQLite database"``, ``"an empty file"``, ``"of an unknown kind"``…).

    Raises
    ------
    ReaderError
        When the path is missing, a folder, or unreadable.
    """
    p = Path(path)
    try:
        if p.is_dir():
            if (p / "metadata.yaml").exists():
                return "a ROS 2 bag folder"
            raise ReaderError(f"{p}: is a folder, not a recording")
        with open(p, "rb") as fh:
            head = fh.read(16)
    except FileNotFoundError:
        raise ReaderError(f"{p}: no such file") from None
    except OSError as exc:
        raise ReaderError(f"{p}: cannot open: {exc.strerror or exc}") from None
    if not head:
        return "an empty file"
    for magic, kind in _KINDS:
        if head.startswith(magic):
            return kind
    return "of an unknown kind"
