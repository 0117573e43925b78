"""Sessions under a prefix of an object store (``ftlog batch s3://bucket/fleet/``), by name
and layout only, as :func:`ftlog.fleet.find_sessions` finds them in a folder."""

from __future__ import annotations

from ftlog.errors import FtlogError
from ftlog.io.paths import SESSION_SUFFIXES
from ftlog.storage.remote import exists, listing, stat
from ftlog.storage.url import StorageError, join, redact

__all__ = ["find_urls", "recordings_at"]


def _is_bag_folder(url: str) -> bool:
    return exists(join(url, "metadata.yaml"))


def recordings_at(url: str) -> list[str]:
    """The recordings directly under a prefix (as :func:`ftlog.io.paths.recordings_in`):
    objects first, then bag folders, each sorted."""
    items = listing(url)
    files = [u for u, k in items if k == "file" and u.endswith(SESSION_SUFFIXES)]
    return files + [u for u, k in items if k != "file" and _is_bag_folder(u)]


def find_urls(url: str) -> list[str]:
    """The sessions of ``url``: itself when it names an object or a ROS 2 bag folder; else
    every recording and ROS 2 bag folder under it, and each prefix there that holds the
    several files of one session."""
    try:
        if stat(url).get("type") != "directory":
            return [url]
    except FtlogError:
        raise StorageError(f"{redact(url)}: no such session or prefix") from None
    if _is_bag_folder(url):
        return [url]
    out = []
    for child, kind in listing(url):
        if kind == "file":
            if child.endswith(SESSION_SUFFIXES):
                out.append(child)
        elif _is_bag_folder(child) or recordings_at(child):
            out.append(child)
    return sorted(out)
