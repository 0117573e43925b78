"""Sessions under a prefix of an object store (``ftlog batch s3://bucket/fleet/``), by name
and layout only, as :func:`ftlog.fleet.find_sessions` finds them in a folder."""

from __future__ import annotations

from ftlog.storage.remote import exists, isdir, listing
from ftlog.storage.url import StorageError, join, redact

SESSION_SUFFIXES = (".mcap", ".bag")


def _is_bag_folder(url: str) -> bool:
    return exists(join(url, "metadata.yaml"))


def find_urls(url: str) -> list[str]:
    """The sessions of ``url``: itself when it names an object or a ROS 2 bag folder; else
    every recording and ROS 2 bag folder under it, and each prefix there that holds the
    several files of one session."""
    if not isdir(url):
        if not exists(url):
            raise StorageError(f"{redact(url)}: no such session or prefix")
        return [url]
    if _is_bag_folder(url):
        return [url]
    out = []
    for child, kind in listing(url):
        if kind == "file":
            if child.endswith(SESSION_SUFFIXES):
                out.append(child)
        elif _is_bag_folder(child) or any(
            (k == "file" and c.endswith(SESSION_SUFFIXES)) or _is_bag_folder(c)
            for c, k in listing(child)
        ):
            out.append(child)
    return sorted(out)
