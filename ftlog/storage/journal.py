"""``ftlog batch``'s manifest in an object store, where nothing can be appended to.

Each finished session is one small object, ``OUT/.manifest/<stem>.json`` (one manifest line;
a PUT is whole or absent), written by the batch process once the session's worker has
published every output; the finished batch writes ``OUT/manifest.jsonl`` (one line per
session, atomically) and removes those objects. A rerun reads both, the objects last, so a
batch killed midway resumes with every session it finished.
"""

from __future__ import annotations

import contextlib
import json
from typing import Any

from ftlog.storage.outputs import put_text
from ftlog.storage.remote import exists, listing, retrying
from ftlog.storage.url import filesystem, join

MANIFEST = "manifest.jsonl"
ENTRIES = ".manifest"


def _entry(line: str) -> dict[str, Any] | None:
    try:
        e = json.loads(line)
    except ValueError:
        return None
    ok = isinstance(e, dict) and isinstance(e.get("stem"), str)
    return e if ok and isinstance(e.get("summary"), dict) else None


def _text(url: str) -> str:
    fs, path = filesystem(url)
    data: bytes = retrying(lambda: fs.cat_file(path), url)
    return data.decode("utf-8", "replace")


def read(url: str) -> dict[str, dict[str, Any]]:
    """The manifest's entries by session stem, as :func:`ftlog.fleet.read_manifest` gives
    them, from the store (the compacted manifest, then each session's own entry)."""
    entries: dict[str, dict[str, Any]] = {}
    lines: list[str] = []
    if exists(join(url, MANIFEST)):
        lines += _text(join(url, MANIFEST)).splitlines()
    if exists(join(url, ENTRIES)):
        for child, kind in listing(join(url, ENTRIES)):
            if kind == "file" and child.endswith(".json"):
                lines.append(_text(child))
    for line in lines:
        e = _entry(line)
        if e is not None:
            entries[e["stem"]] = e
    return entries


class Journal:
    """The file-like journal :func:`ftlog.fleet.run_batch` writes lines to: each line is
    its session's own object."""

    def __init__(self, url: str) -> None:
        self.url = url

    def write(self, line: str) -> None:
        e = _entry(line)
        if e is not None:
            put_text(join(self.url, ENTRIES, f"{e['stem']}.json"), line)

    def flush(self) -> None:
        """Each line is in the store once written."""

    def close(self) -> None:
        """Nothing is held open."""


def compact(url: str, text: str) -> None:
    """The whole manifest ``text`` as ``manifest.jsonl``, then the sessions' own entries
    removed (a rerun that finds both reads the same)."""
    put_text(join(url, MANIFEST), text)
    fs, path = filesystem(join(url, ENTRIES))
    with contextlib.suppress(FileNotFoundError, OSError):
        if fs.exists(path):
            fs.rm(path, recursive=True)
