"""Outputs at a URL, each written whole or not at all.

The outputs are written into a local temporary folder by the same writers as on a disk
(each atomically there); then every file is uploaded to a temporary key beside its target
(a multipart upload is aborted by the store's client when it fails), and moved to its
name (a copy inside the store, then the temporary key deleted). A reader of the target
sees the old object or the whole new one, never a part; a failed upload leaves no key.
"""

from __future__ import annotations

import contextlib
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

from ftlog.errors import ExportError
from ftlog.storage.remote import retrying
from ftlog.storage.url import filesystem, is_url, join, redact

__all__ = ["output_dir", "output_file", "publish", "put_file", "put_text"]


def put_file(local: Path, url: str) -> None:
    """Upload ``local`` to ``url`` atomically (temporary key, then a move)."""
    fs, path = filesystem(url)
    head, _, leaf = path.rstrip("/").rpartition("/")
    tmp = f"{head}/.{leaf}.{uuid.uuid4().hex[:12]}.tmp"
    try:
        retrying(lambda: fs.put_file(str(local), tmp), f"upload to {url}")
        retrying(lambda: fs.mv(tmp, path), f"upload to {url}")
    except Exception as exc:
        with contextlib.suppress(Exception):
            fs.rm(tmp)
        raise ExportError(f"cannot write {redact(url)}: {redact(str(exc))}") from None


def put_text(url: str, text: str) -> None:
    """``text`` (UTF-8) to ``url`` atomically."""
    with tempfile.TemporaryDirectory(prefix="ftlog-put-") as tmp:
        f = Path(tmp) / "text"
        f.write_text(text, encoding="utf-8")
        put_file(f, url)


def publish(folder: Path, url: str, last: tuple[str, ...] = ("report.md",)) -> list[str]:
    """Every file under ``folder`` to the prefix ``url`` (the names in ``last`` after the
    others: a report there means the outputs beside it are complete); returns the URLs."""
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    files.sort(key=lambda p: p.name in last)
    out = []
    for f in files:
        target = join(url, *f.relative_to(folder).parts)
        put_file(f, target)
        out.append(target)
    return out


@contextlib.contextmanager
def output_dir(out: str | Path) -> Iterator[Path]:
    """A local folder to write ``out``'s outputs into: ``out`` itself, or for a URL a
    temporary folder published to it when the block ends without an error (nothing is
    published when it fails)."""
    if not is_url(out):
        yield Path(out)
        return
    with tempfile.TemporaryDirectory(prefix="ftlog-out-") as tmp:
        yield Path(tmp)
        publish(Path(tmp), str(out))


@contextlib.contextmanager
def output_file(out: str | Path) -> Iterator[Path]:
    """A local path to write the file ``out`` at (itself, or for a URL a temporary file
    uploaded to it when the block ends without an error)."""
    if not is_url(out):
        yield Path(out)
        return
    with tempfile.TemporaryDirectory(prefix="ftlog-out-") as tmp:
        local = Path(tmp) / Path(str(out).rstrip("/").rsplit("/", 1)[-1])
        yield local
        if local.exists():
            put_file(local, str(out))
        for extra in sorted(Path(tmp).iterdir()):  # files written beside it (identify's)
            if extra != local and extra.is_file():
                put_file(extra, join(str(out).rsplit("/", 1)[0], extra.name))
