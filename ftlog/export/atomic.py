"""Atomic output: write to a temporary name beside the target, rename on success."""

from __future__ import annotations

import contextlib
import glob
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from ftlog.errors import ExportError

__all__ = ["RELEASE_ON_THREAD_BYTES", "AtomicFile", "atomic_path", "write_text"]

#: a replaced file larger than this is closed, and so freed, on a thread of its own
RELEASE_ON_THREAD_BYTES = 16 << 20


class AtomicFile:
    """A temporary path in ``target``'s folder (:attr:`tmp`), with the target's permissions
    as a new file would have them: :meth:`commit` renames it to ``target``, :meth:`discard`
    removes it (``target`` is left as it was).

    A temporary file of the same target left by a run that was killed (no cleanup runs on
    SIGKILL) is removed first: an output is written by one run at a time."""

    def __init__(self, target: str | Path) -> None:
        self.target = Path(target)
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            for stale in self.target.parent.glob(f".{glob.escape(self.target.name)}.*.tmp"):
                with contextlib.suppress(OSError):
                    stale.unlink()
            fd, name = tempfile.mkstemp(
                prefix=f".{self.target.name}.", suffix=".tmp", dir=self.target.parent
            )
        except OSError as exc:
            raise ExportError(f"cannot write {self.target}: {exc.strerror or exc}") from None
        os.close(fd)
        self.tmp = Path(name)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.tmp, 0o666 & ~umask)

    def commit(self) -> None:
        """Rename the temporary file to the target. A large file it replaces is let go on
        a thread: the file system frees its blocks when its last descriptor closes, ~0.1 s
        for a 136 MB frame table, which the analysis need not wait for."""
        old = None
        with contextlib.suppress(OSError):
            if self.target.stat().st_size > RELEASE_ON_THREAD_BYTES:
                old = os.open(self.target, os.O_RDONLY)
        try:
            os.replace(self.tmp, self.target)
        finally:
            if old is not None:
                threading.Thread(target=os.close, args=(old,), daemon=True).start()

    def discard(self) -> None:
        with contextlib.suppress(OSError):
            self.tmp.unlink()


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path in ``target``'s folder; on success rename it to ``target``.

    On any exception the temporary file is removed and ``target`` is left as it was, so an
    interrupted run never leaves a half-written output.
    """
    out = AtomicFile(target)
    try:
        yield out.tmp
        out.commit()
    except BaseException:
        out.discard()
        raise


def write_text(target: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")
