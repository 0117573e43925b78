"""One object of a store, read by byte ranges: with bounded retries, several ranges in
flight, and a count of the bytes read against the object's size.

A dropped connection or a throttling answer is retried :data:`RETRIES` times with a backoff
that doubles from :data:`BACKOFF_S` up to :data:`BACKOFF_MAX_S`; then the read fails with one
line (:class:`~ftlog.errors.ReaderError`). A missing object or a refused permission is not
retried.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

from ftlog.errors import ReaderError
from ftlog.storage.url import StorageError, filesystem, redact

__all__ = [
    "BACKOFF_MAX_S",
    "BACKOFF_S",
    "BLOCK",
    "IN_FLIGHT",
    "JOIN_GAP",
    "MAX_READ",
    "RETRIES",
    "RangedFile",
    "RemoteObject",
    "bytes_of",
    "download_tree",
    "exists",
    "identity",
    "listing",
    "local_copy",
    "local_tree",
    "plan",
    "retrying",
    "size_of",
    "stat",
    "tree_url",
]

T = TypeVar("T")

#: attempts after the first, for a read that fails with a connection or throttling error
RETRIES = 4
#: the first wait before a retry, s (doubled at each, up to BACKOFF_MAX_S)
BACKOFF_S = 0.25
BACKOFF_MAX_S = 4.0
#: ranged reads in flight at once (threads; the store's client releases the interpreter)
IN_FLIGHT = 4
#: reads of neighbouring ranges are joined when the gap between them is at most this (bytes:
#: a skipped stretch longer than this costs more to read than one more request in flight)
JOIN_GAP = 128 << 10
#: ...up to this many bytes a read (one range longer than this is read alone)
MAX_READ = 8 << 20
#: the block a small read fetches (file-like reading: a bag's index)
BLOCK = 16 << 10

_FINAL = (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError)


def retrying(fn: Callable[[], T], what: str) -> T:
    """``fn()``, retried on a transient error (bounded, with backoff); one line otherwise."""
    wait = BACKOFF_S
    for attempt in range(RETRIES + 1):
        try:
            return fn()
        except _FINAL as exc:
            raise ReaderError(f"{redact(what)}: {_why(exc)}") from None
        except Exception as exc:
            if "Credential" in type(exc).__name__:  # botocore's: no retry mends them
                raise ReaderError(f"{redact(what)}: {_why(exc)}") from None
            if attempt == RETRIES:
                raise ReaderError(
                    f"{redact(what)}: failed after {RETRIES + 1} attempts ({_why(exc)})"
                ) from None
            time.sleep(wait)
            wait = min(2 * wait, BACKOFF_MAX_S)
    raise AssertionError("unreachable")  # pragma: no cover


def _why(exc: BaseException) -> str:
    if isinstance(exc, FileNotFoundError):
        return "no such object"
    if isinstance(exc, PermissionError):
        return "access denied"
    return redact(f"{type(exc).__name__}: {exc}")


class RemoteObject:
    """An object at ``url``: :attr:`size`, and :meth:`read` / :meth:`fetch` of byte ranges,
    counted in :attr:`bytes_read`."""

    def __init__(self, url: str, size: int | None = None) -> None:
        self.url = url
        self.fs, self.path = filesystem(url)
        self.size = int(size if size is not None else retrying(self._size, url))
        self.bytes_read = 0
        self.reads = 0
        self._lock = threading.Lock()

    @classmethod
    def at(cls, url: str) -> RemoteObject | None:
        """The object at ``url``, or None where ``url`` is a prefix (one request)."""
        info = stat(url)
        return None if info.get("type") == "directory" else cls(url, int(info["size"]))

    def _size(self) -> int:
        info = self.fs.info(self.path)
        if info.get("type") == "directory":
            raise IsADirectoryError(self.path)
        return int(info["size"])

    def read(self, start: int, end: int) -> bytes:
        """Bytes ``[start, end)`` (fewer where the object ends before ``end``)."""
        start, end = max(0, start), min(end, self.size)
        if end <= start:
            return b""
        data: bytes = retrying(
            lambda: bytes(self.fs.cat_file(self.path, start=start, end=end)),
            f"{self.url} (bytes {start}-{end})",
        )
        with self._lock:
            self.bytes_read += len(data)
            self.reads += 1
        return data

    def fetch(self, ranges: Iterable[tuple[int, int]]) -> Iterator[tuple[int, memoryview]]:
        """Each range ``(start, end)`` in order, as ``(start, bytes)``: neighbouring ranges
        read together (up to :data:`MAX_READ`), :data:`IN_FLIGHT` reads at once, the
        results in the order asked."""
        groups = plan(ranges)
        with ThreadPoolExecutor(IN_FLIGHT, thread_name_prefix="ftlog-fetch") as pool:
            window: deque[tuple[list[tuple[int, int]], int, Future[bytes]]] = deque()
            it = iter(groups)
            try:
                for g in it:
                    window.append((g, g[0][0], pool.submit(self.read, g[0][0], g[-1][1])))
                    if len(window) >= IN_FLIGHT:
                        break
                while window:
                    g, base, fut = window.popleft()
                    data = memoryview(fut.result())
                    nxt = next(it, None)
                    if nxt is not None:
                        window.append((nxt, nxt[0][0], pool.submit(self.read, *_span(nxt))))
                    for a, b in g:
                        yield a, data[a - base : b - base]
            finally:
                for _, _, f in window:
                    f.cancel()

    def spool(self, target: Path) -> None:
        """The whole object into the local file ``target``, in one streaming pass (a read
        at a time, never the whole object in memory)."""
        with open(target, "wb") as out:
            pos = 0
            while pos < self.size:
                block = self.read(pos, pos + MAX_READ)
                if not block:
                    break
                out.write(block)
                pos += len(block)


def _span(g: list[tuple[int, int]]) -> tuple[int, int]:
    return g[0][0], g[-1][1]


def plan(ranges: Iterable[tuple[int, int]]) -> list[list[tuple[int, int]]]:
    """Ranges (in the order given, each kept whole) grouped into reads: a range joins the
    read before it when it starts at most :data:`JOIN_GAP` after it ends and the read stays
    within :data:`MAX_READ`."""
    groups: list[list[tuple[int, int]]] = []
    for a, b in ranges:
        if groups:
            g = groups[-1]
            if 0 <= a - g[-1][1] <= JOIN_GAP and b - g[0][0] <= MAX_READ:
                g.append((a, b))
                continue
        groups.append([(a, b)])
    return groups


class RangedFile:
    """A read-only, seekable file over a :class:`RemoteObject`, as readers that take a file
    object want (rosbags' ROS 1 reader): small reads are served from a block of
    :data:`BLOCK` bytes, large ones read as asked; :meth:`prefetch` has ranges that will be
    read next fetched ahead, several at once."""

    def __init__(self, obj: RemoteObject) -> None:
        self.obj = obj
        self.pos = 0
        self.block = (0, b"")
        self.ahead: dict[int, bytes] = {}
        self._feed: Iterator[tuple[int, memoryview]] | None = None
        self.closed = False

    def prefetch(self, ranges: list[tuple[int, int]]) -> None:
        self._feed = self.obj.fetch(ranges)

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self.pos

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self.pos, os.SEEK_END: self.obj.size}[whence]
        self.pos = max(0, base + offset)
        return self.pos

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = self.obj.size - self.pos
        start, end = self.pos, min(self.pos + n, self.obj.size)
        if end <= start:
            return b""
        data = self._ahead(start, end)
        if data is None:
            b0, blk = self.block
            if not (b0 <= start and end <= b0 + len(blk)):
                if end - start >= BLOCK:
                    data = self.obj.read(start, end)
                else:
                    self.block = (start, self.obj.read(start, start + BLOCK))
                    b0, blk = self.block
            if data is None:
                data = blk[start - b0 : end - b0]
        self.pos = start + len(data)
        return data

    def _ahead(self, start: int, end: int) -> bytes | None:
        got = self.ahead.pop(start, None)
        while got is None and self._feed is not None:
            nxt = next(self._feed, None)
            if nxt is None:
                self._feed = None
                break
            a, view = nxt
            if a == start:
                got = bytes(view)
            elif a > start:
                self.ahead[a] = bytes(view)
                break
        if got is None or len(got) < end - start:
            return None
        return got[: end - start]

    def readline(self) -> bytes:
        out = b""
        while not out.endswith(b"\n"):
            c = self.read(min(BLOCK, max(1, self.obj.size - self.pos)))
            if not c:
                break
            i = c.find(b"\n")
            if i >= 0:
                self.pos -= len(c) - i - 1
                c = c[: i + 1]
            out += c
        return out

    def close(self) -> None:
        self.closed = True
        self._feed = None
        self.ahead.clear()

    def __enter__(self) -> RangedFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fresh(url: str) -> tuple[Any, str]:
    """The file system of ``url`` with no listing cached (another process may have written
    there since: a batch's workers)."""
    fs, path = filesystem(url)
    fs.invalidate_cache()
    return fs, path


def stat(url: str) -> dict[str, Any]:
    """What the store says of ``url`` (``type``: ``file`` or ``directory``, ``size``)."""
    fs, path = _fresh(url)
    info: dict[str, Any] = retrying(lambda: fs.info(path), url)
    return info


def size_of(url: str) -> int:
    """The bytes of the object ``url``, or of every object under the prefix ``url`` (a ROS 2
    bag folder, the several files of one session); nothing is read for it."""
    fs, path = _fresh(url)

    def total() -> int:
        info: dict[str, Any] = fs.info(path)
        if info.get("type") != "directory":
            return int(info["size"])
        found: dict[str, dict[str, Any]] = fs.find(path, detail=True)
        return sum(int(v.get("size") or 0) for v in found.values())

    return int(retrying(total, url))


def bytes_of(where: str | Path) -> int:
    """A recording's bytes, nothing of it read: a file's, a folder's files' (a ROS 2 bag),
    an object's or a prefix's objects' (:func:`size_of`; a URL given as text).

    Raises
    ------
    OSError
        A local file that cannot be stat'ed.
    ReaderError
        A store that cannot say.
    """
    from ftlog.storage.url import is_url

    if is_url(where):
        return size_of(str(where))
    p = Path(where)
    if p.is_file():
        return p.stat().st_size
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def exists(url: str) -> bool:
    fs, path = _fresh(url)
    return bool(retrying(lambda: fs.exists(path), url))


def listing(url: str) -> list[tuple[str, str]]:
    """``(url, "file" | "directory")`` of what is directly under the prefix ``url``."""
    fs, path = _fresh(url)
    proto = url.split("://", 1)[0]
    entries: list[dict[str, Any]] = retrying(lambda: fs.ls(path, detail=True), url)
    out = []
    for e in entries:
        name = str(e["name"]).rstrip("/")
        if name == path.rstrip("/"):
            continue
        full = name if "://" in name else f"{proto}://{name}"
        out.append((full, "directory" if e.get("type") == "directory" else "file"))
    return sorted(out)


def identity(url: str) -> str:
    """What identifies an object's content without reading it: its name, size and the
    store's checksum or ETag (a prefix: the same of every object under it)."""
    import hashlib
    import json

    fs, path = filesystem(url)

    def infos() -> list[dict[str, Any]]:
        info: dict[str, Any] = fs.info(path)
        if info.get("type") == "directory":
            found: dict[str, dict[str, Any]] = fs.find(path, detail=True)
            return [found[k] for k in sorted(found)]
        return [info]

    h = hashlib.sha256()
    for info in retrying(infos, url):
        tag = next(
            (info[k] for k in ("ETag", "etag", "md5Hash", "content_md5", "mtime") if k in info),
            None,
        )
        h.update(json.dumps([str(info["name"]), info.get("size"), str(tag)]).encode())
    return h.hexdigest()


def download_tree(url: str, target: Path) -> None:
    """Every object under the prefix ``url`` into the folder ``target`` (a ROS 2 bag
    folder: SQLite reads only local files)."""
    target.mkdir(parents=True, exist_ok=True)
    for child, kind in listing(url):
        dest = target / child.rstrip("/").rsplit("/", 1)[-1]
        if kind == "directory":
            download_tree(child, dest)
        else:
            RemoteObject(child).spool(dest)


_COPIES: dict[str, Path] = {}


def local_copy(url: str, max_bytes: int | None = None) -> Path:
    """A local copy of the object ``url`` under its own name (a robot description: the
    model's parser reads a file), made once per process in a temporary folder removed at
    exit; an object over ``max_bytes`` is refused before any of it is read."""
    if url not in _COPIES:
        import atexit
        import tempfile

        obj = RemoteObject(url)
        if max_bytes is not None and obj.size > max_bytes:
            raise StorageError(
                f"{redact(url)}: {obj.size} bytes, over the {max_bytes} bytes it may have"
            )
        folder = Path(tempfile.mkdtemp(prefix="ftlog-copy-"))
        atexit.register(shutil.rmtree, folder, True)
        target = folder / url.rstrip("/").rsplit("/", 1)[-1]
        obj.spool(target)
        _COPIES[url] = target
    return _COPIES[url]


_TREES: dict[str, Path] = {}


def local_tree(url: str, suffixes: Iterable[str], max_bytes: int, max_files: int) -> Path:
    """A local copy of the objects under the prefix ``url`` whose names end in one of
    ``suffixes`` (case-insensitive), in their folders: ROS packages whose meshes, xacro and
    ``package.xml`` the description's readers take as files. Made once per process in a
    temporary folder removed at exit; a prefix holding more than ``max_files`` such objects
    or ``max_bytes`` of them is refused before any is read (one line, the URL redacted)."""
    if url in _TREES:
        return _TREES[url]
    import atexit
    import tempfile

    fs, root = _fresh(url)
    ends = tuple(x.lower() for x in suffixes)

    def find() -> dict[str, dict[str, Any]]:
        found: dict[str, dict[str, Any]] = fs.find(root, detail=True)
        return found

    found = retrying(find, url)
    base = root.rstrip("/") + "/"
    wanted = sorted(
        (k, int(v.get("size") or 0))
        for k, v in found.items()
        if k.startswith(base) and k.lower().endswith(ends) and v.get("type") != "directory"
    )
    total = sum(n for _, n in wanted)
    if not wanted:
        raise StorageError(
            f"{redact(url)}: no {', '.join(ends)} file under it (is it the packages' folder?)"
        )
    if len(wanted) > max_files or total > max_bytes:
        raise StorageError(
            f"{redact(url)}: {len(wanted)} files of {total} bytes to copy, over the "
            f"{max_files} files or {max_bytes} bytes a package path may hold"
        )
    folder = Path(tempfile.mkdtemp(prefix="ftlog-tree-"))
    atexit.register(shutil.rmtree, folder, True)
    proto = url.split("://", 1)[0]
    for key, _ in wanted:
        rel = Path(key[len(base) :])
        if rel.is_absolute() or ".." in rel.parts:
            continue  # (a key that would leave the folder)
        dest = folder / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        RemoteObject(key if "://" in key else f"{proto}://{key}").spool(dest)
    _TREES[url] = folder
    return folder


def tree_url(path: Path) -> str | None:
    """The URL (redacted) a path inside a :func:`local_tree` copy stands for; None for any
    other path."""
    for url, folder in _TREES.items():
        if path == folder or folder in path.parents:
            rel = path.relative_to(folder).as_posix()
            return redact(url.rstrip("/") + ("/" + rel if rel != "." else ""))
    return None
