"""Which paths are recordings, by name and layout only (no reading: light enough for the
batch process, which must not import the readers)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["SESSION_SUFFIXES", "is_recording", "recordings_in"]

SESSION_SUFFIXES = (".mcap", ".bag")


def is_recording(p: Path) -> bool:
    """An MCAP file, a ROS 1 bag or a ROS 2 bag folder (by name and layout, not content)."""
    if p.is_file():
        return p.suffix in SESSION_SUFFIXES
    return p.is_dir() and (p / "metadata.yaml").exists()


def recordings_in(folder: Path) -> list[Path]:
    """The recordings directly in a plain folder: files first, then bag folders, each sorted."""
    items = [q for q in folder.iterdir() if is_recording(q)]
    return sorted(q for q in items if q.is_file()) + sorted(q for q in items if q.is_dir())
