"""Recordings at a URL (``s3://``, ``gs://``, ``az://``, ``http(s)://``, ``file://``).

- MCAP: by its summary and chunk index, then only the chunks in use
  (:mod:`ftlog.io.mcap_ranged`); an object without summary, index or footer (a recording cut
  short) in one streaming pass into a local temporary file, then read as a local file is (a
  truncated object salvaged as a truncated file).
- ROS 1 bags: rosbags' reader on a ranged file (:class:`~ftlog.storage.remote.RangedFile`):
  the index, then the chunks of the wanted connections, fetched ahead several at once; the
  other connections' log times come from the index.
- ROS 2 bag folders (``metadata.yaml`` and its files under a prefix): copied into a local
  temporary folder (SQLite reads local files only), then read as a local folder.

Every read is counted: :func:`reads` gives ``(url, bytes read, object size, requests)`` per
object.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ftlog.errors import ReaderError
from ftlog.io.batch import Batch
from ftlog.io.sniff import MCAP_MAGIC
from ftlog.storage.remote import RangedFile, RemoteObject, exists, stat
from ftlog.storage.url import join, name, redact

__all__ = [
    "bag1_messages",
    "bag1_start_ns",
    "kind_at",
    "local_folder",
    "read_raw_url",
    "reads",
    "scan_url",
    "session_urls",
    "sniff_url",
    "stream_mcap",
]

Progress = Callable[[str], None]

_READS: list[tuple[str, int, int, int]] = []


def reads(clear: bool = False) -> list[tuple[str, int, int, int]]:
    """``(url, bytes read, object size, requests)`` of every object read in this process so
    far (since the last ``clear``)."""
    out = list(_READS)
    if clear:
        _READS.clear()
    return out


def _count(obj: RemoteObject) -> None:
    _READS.append((obj.url, obj.bytes_read, obj.size, obj.reads))


def sniff_url(url: str, obj: RemoteObject | None = None) -> str:
    """As :func:`ftlog.io.sniff.sniff`, for a URL: ``obj`` is the object at it, None for a
    prefix (see :meth:`RemoteObject.at`)."""
    if obj is None:
        if exists(join(url, "metadata.yaml")):
            return "a ROS 2 bag folder"
        return "a folder"
    head = obj.read(0, 16)
    if not head:
        return "an empty file"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(b"#ROSBAG V2.0"):
        return "a ROS 1 bag"
    return "of an unknown kind"


def session_urls(url: str) -> list[str]:
    """A session given as one URL: the recording, or the recordings of a prefix that holds
    the several files of one session (as :func:`ftlog.io.session.session_files`)."""
    if stat(url).get("type") != "directory" or exists(join(url, "metadata.yaml")):
        return [url]
    from ftlog.storage.sessions import recordings_at

    found = recordings_at(url)
    if not found:
        raise ReaderError(f"{url}: a prefix with no recording (.mcap, .bag, ROS 2 bag folder)")
    return found


def read_raw_url(url: str, say: Progress) -> Any:
    """:func:`ftlog.io.session.read_raw` of a URL (a :class:`~ftlog.io.session.RawSession`)."""
    obj = RemoteObject.at(url)
    raw = _read(url, obj, sniff_url(url, obj), say)
    raw.path = redact(url)  # a URL's user info or query (a signature) in no output
    return raw


def _read(url: str, obj: RemoteObject | None, kind: str, say: Progress) -> Any:
    from ftlog.io import session as s

    if kind == "mcap" and obj is not None:
        return _mcap(obj, say)
    if kind == "a ROS 1 bag" and obj is not None:
        return _bag1(obj, say)
    if kind == "a ROS 2 bag folder":
        with local_folder(url) as local:
            raw = s.read_raw_bag(local, "rosbag2", say)
        raw.path = url
        raw.problems = [p.replace(str(local), url) for p in raw.problems]
        return raw
    if kind == "a folder":
        raise ReaderError(f"{url}: is a prefix, not a recording")
    raise ReaderError(
        f"{url}: is {kind}, not a recording (ftlog reads MCAP files, ROS 1 bags "
        "and ROS 2 bag folders)"
    )


def kind_at(url: str) -> str:
    """:func:`sniff_url` of ``url`` (a stat, and for an object its first 16 bytes)."""
    return sniff_url(url, RemoteObject.at(url))


@contextlib.contextmanager
def local_folder(url: str) -> Iterator[Path]:
    """A ROS 2 bag folder at ``url`` copied into a local temporary folder (SQLite reads
    local files only), removed afterwards."""
    from ftlog.storage.remote import download_tree

    with tempfile.TemporaryDirectory(prefix="ftlog-bag-") as tmp:
        local = Path(tmp) / name(url)
        download_tree(url, local)
        yield local


def scan_url(
    obj: RemoteObject,
    want: Callable[[Any], bool],
    prog: Callable[[int, int], None] | None,
    sink: Callable[..., bool] | None,
    predecode: Callable[..., Any] | None,
    say: Progress,
    keep_log: bool = True,
    counts: bool = True,
) -> Any:
    """:func:`ftlog.io.mcap_container.scan_mcap` of an MCAP object (its arguments and
    result): by its summary and chunk index (:func:`ftlog.io.mcap_ranged.scan_object`; with
    ``counts`` False the chunks no wanted channel is in are not read at all); an object with
    no summary or index, or cut short, in one streaming pass into a local temporary file
    (removed when scanned: the mapping of its pages stays valid), scanned as a file is."""
    from ftlog.io.mcap_container import scan_mcap
    from ftlog.io.mcap_ranged import scan_object

    res = scan_object(obj, want, prog, sink, predecode, keep_log, counts)
    if res is not None:
        return res
    url = obj.url
    say(f"{redact(url)}: no summary and chunk index (or cut short): read in one pass")
    tmp = tempfile.NamedTemporaryFile(prefix="ftlog-", suffix=".mcap", delete=False)  # noqa: SIM115
    tmp.close()
    spooled = Path(tmp.name)
    try:
        obj.spool(spooled)
        res = scan_mcap(spooled, want, prog, sink, predecode, keep_log)
    except ReaderError as exc:  # named by its URL, not the local copy
        raise ReaderError(redact(str(exc).replace(str(spooled), url))) from None
    finally:
        spooled.unlink(missing_ok=True)
    res.bytes_read = obj.bytes_read
    return res


def stream_mcap(
    url: str,
    want: Callable[[Any], bool],
    sink: Callable[..., bool],
    predecode: Callable[..., Any] | None,
    say: Progress,
) -> Any:
    """An MCAP object read once for a stream (the block engine's source): its wanted
    channels' batches to ``sink`` in file order, a bounded number of ranges in flight
    (:meth:`RemoteObject.fetch`), never the whole object in memory; the other chunks not
    read. Returns the :class:`~ftlog.io.mcap_container.ScanResult` (its reads counted in
    :func:`reads`)."""
    obj = RemoteObject(url)
    try:
        return scan_url(obj, want, None, sink, predecode, say, keep_log=False, counts=False)
    finally:
        _count(obj)


def _mcap(obj: RemoteObject, say: Progress) -> Any:
    from ftlog.io import session as s

    def scan(_p: object, want: Any, prog: Any, sink: Any, predecode: Any) -> Any:
        return scan_url(obj, want, prog, sink, predecode, say)

    try:
        raw = s.read_raw_mcap(obj.url, say, scan)
    finally:
        _count(obj)
    raw.partial = raw.partial and raw.partial.replace("file cut", "object cut")
    return raw


class _ObjectPath:
    """What rosbags' ROS 1 reader asks of a path, for an object."""

    def __init__(self, obj: RemoteObject) -> None:
        self.obj = obj
        self.file = RangedFile(obj)

    def exists(self) -> bool:
        return True

    def open(self, *args: Any, **kwargs: Any) -> RangedFile:
        return self.file

    def __str__(self) -> str:
        return self.obj.url


def _open_bag1(obj: RemoteObject) -> tuple[Any, _ObjectPath]:
    """rosbags' ROS 1 reader on the object, opened (its index read)."""
    from rosbags.rosbag1 import Reader as Reader1

    where = _ObjectPath(obj)
    try:
        reader = Reader1(where)  # type: ignore[arg-type]
        reader.open()
    except Exception as exc:
        why = redact(f"{obj.url}: cannot open the bag ({type(exc).__name__}: {exc})")
        raise ReaderError(why) from None
    return reader, where


def _fetch_ahead(reader: Any, where: _ObjectPath, want: list[Any]) -> None:
    """The chunks of the connections ``want``, fetched ahead in file order."""
    need = sorted({e.chunk_pos for c in want for e in reader.indexes.get(c.id, [])})
    heads = [reader.chunks[p] for p in need]
    where.file.prefetch([(h.datapos, h.datapos + h.datasize) for h in heads])


def bag1_messages(url: str, wanted: Callable[[str, str], bool]) -> Iterator[tuple[Any, int, Any]]:
    """The messages of a ROS 1 bag object's connections ``wanted(topic, type)`` accepts, as
    rosbags' ``Reader.messages`` gives them (in time order): the index, then only those
    connections' chunks, fetched ahead (a bounded number in flight); its reads counted in
    :func:`reads`."""
    obj = RemoteObject(url)
    try:
        reader, where = _open_bag1(obj)
        try:
            want = [c for c in reader.connections if wanted(c.topic, c.msgtype)]
            _fetch_ahead(reader, where, want)
            if want:
                yield from reader.messages(connections=want)
        finally:
            reader.close()
    finally:
        _count(obj)


def bag1_start_ns(url: str) -> int | None:
    """A ROS 1 bag object's earliest log time, from its index (None: no message)."""
    reader, _ = _open_bag1(RemoteObject(url))
    try:
        return int(reader.start_time) if reader.message_count else None
    finally:
        reader.close()


def _bag1(obj: RemoteObject, say: Progress) -> Any:
    from ftlog.io import session as s

    url = obj.url
    topics: dict[str, Any] = {}
    problems: list[str] = []
    logs: dict[str, list[Any]] = {}  # log times from the index (connections not read)
    payloads: dict[str, list[bytes]] = {}
    times: dict[str, list[int]] = {}
    try:
        reader, where = _open_bag1(obj)
        try:
            conns = list(reader.connections)
            want = [c for c in conns if s.is_wanted(c.topic, c.msgtype)]
            ids = {c.id for c in want}
            for c in conns:
                topics.setdefault(c.topic, s.RawTopic(c.topic, c.msgtype, "ros1"))
                payloads.setdefault(c.topic, [])
                times.setdefault(c.topic, [])
                logs.setdefault(c.topic, [])
                if c.id not in ids:
                    idx = reader.indexes.get(c.id, [])
                    logs[c.topic].append(np.fromiter((e.time for e in idx), np.int64, len(idx)))
            _fetch_ahead(reader, where, want)
            if want:
                for n, (c, ts, raw) in enumerate(reader.messages(connections=want), 1):
                    times[c.topic].append(int(ts))
                    payloads[c.topic].append(bytes(raw))
                    if n % 500_000 == 0:
                        say(f"read {n} messages")
        finally:
            reader.close()
    except ReaderError:
        raise
    except Exception as exc:
        problems.append(f"the bag could not be read to its end ({type(exc).__name__}: {exc})")
    finally:
        _count(obj)
    for t, rt in topics.items():
        own = np.asarray(times.get(t, []), np.int64)
        rt.log_ns = [np.concatenate([own, *logs.get(t, [])]).astype(np.int64)]
        if payloads.get(t):
            rt.batches = [Batch.from_payloads(payloads[t], times[t])]
    return s.RawSession(url, "ros1-bag", topics, {}, problems)
