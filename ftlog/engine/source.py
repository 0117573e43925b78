"""A recording read once, front to back, as decoded batches in file order, and cut into
time windows of the two streams the analysis uses.

The file is walked on a helper thread (MCAP: ftlog's own scanner, whose chunks are inflated
and decoded ahead; bags: rosbags, a batch of messages at a time) that hands decoded batches
over a bounded queue, so memory holds a few chunks ahead plus the windows still wanted.

A recording at a URL is read the same way through :mod:`ftlog.io.remote`, never whole into
memory: an MCAP by its chunk index, only the chunks of the wanted topics, in file order, a
few ranged reads in flight (one without summary or index: in one streaming pass into a
local temporary file); a ROS 1 bag by its index, then the chunks of the wanted connections
fetched ahead; a ROS 2 bag folder copied into a local temporary folder first.
"""

from __future__ import annotations

import contextlib
import heapq
import queue
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import FtlogError, ReaderError
from ftlog.io.batch import Batch
from ftlog.io.decode import Decoded, decode_batch
from ftlog.io.mcap_container import OP_CHUNK, OP_MESSAGE, ChannelInfo, scan_mcap
from ftlog.io.session import (
    RawSession,
    RawTopic,
    header_stamps,
    is_wanted,
    kind_of,
    open_bag,
    payload_encoding,
    predecode,
)
from ftlog.io.sniff import sniff
from ftlog.storage.url import is_url, redact

#: a recording: a local path, or a URL (``s3://…``)
Source = Path | str

__all__ = [
    "BAG_BATCH",
    "FIRST_RECORD_BYTES",
    "QUEUE_ITEMS",
    "Buffer",
    "End",
    "Item",
    "Source",
    "can_stream",
    "first_log_ns",
    "items",
    "session_items",
]

#: decoded batches the reading thread may be ahead by
QUEUE_ITEMS = 16
#: messages of a topic per batch read from a bag
BAG_BATCH = 16_384


@dataclass
class Item:
    """One batch of one topic: decoded (the streams) or raw (TF, the robot description)."""

    topic: str
    type: str
    encoding: str
    log_ns: NDArray[np.int64]
    decoded: Decoded | None = None
    batch: Batch | None = None
    lo_ns: int = 0  # the batch's least and greatest stamp (decoded batches)
    hi_ns: int = 0


@dataclass
class End:
    """The reading's end: the file's metadata and what went wrong."""

    fmt: str
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    partial: str | None = None


def _item(topic: str, typ: str, enc: str, log: NDArray[np.int64], batch: Batch) -> Item:
    kind = kind_of(typ)
    if kind is None:
        return Item(topic, typ, enc, log, None, batch)
    d = decode_batch(batch, kind, enc)
    return _decoded_item(topic, typ, enc, log, d)


def _decoded_item(topic: str, typ: str, enc: str, log: NDArray[np.int64], d: Decoded) -> Item:
    st = header_stamps(d, log, topic, [])[d.ok] if len(log) else log  # (the reader warns)
    lo, hi = (int(st.min()), int(st.max())) if len(st) else (0, -1)
    return Item(topic, typ, enc, log, d, None, lo, hi)


def _mcap(path: Source, put: Any) -> End:
    def sink(ch: ChannelInfo, batch: Batch, pre: Decoded | None) -> bool:
        enc = payload_encoding(ch.message_encoding)
        if pre is not None:
            put(_decoded_item(ch.topic, ch.schema_name, enc, batch.log_ns, pre))
        else:
            put(_item(ch.topic, ch.schema_name, enc, batch.log_ns, batch))
        return True

    def want(c: ChannelInfo) -> bool:
        return is_wanted(c.topic, c.schema_name)

    if is_url(path):
        from ftlog.io.remote import stream_mcap

        res = stream_mcap(str(path), want, sink, predecode, lambda _m: None)
    else:
        res = scan_mcap(path, want, None, sink, predecode, keep_log=False)
    fmt = "mcap-" + (
        "ros1"
        if any(c.message_encoding.startswith("ros1") for c in res.channels.values())
        else "ros2"
    )
    problems = list(res.problems)
    if res.bad_chunks:
        problems.append(f"{res.bad_chunks} damaged chunks skipped")
    cut = "object cut" if is_url(path) else "file cut"
    partial = (
        f"partial: {cut} at byte {res.truncated_at} of {res.file_size}"
        if res.truncated_at is not None
        else None
    )
    return End(fmt, res.metadata, problems, partial)


def _bag(path: Source, kind: str, put: Any) -> End:
    if is_url(path) and kind == "rosbag2":  # SQLite reads local files only
        from ftlog.io.remote import local_folder

        url = str(path)
        with local_folder(url) as local:
            try:
                end = _bag(local, kind, put)
            except ReaderError as exc:  # named by its URL, not the local copy
                raise ReaderError(str(exc).replace(str(local), redact(url))) from None
        end.problems = [p.replace(str(local), redact(url)) for p in end.problems]
        return end
    enc = "ros1" if kind == "rosbag1" else "cdr"
    problems: list[str] = []
    pending: dict[int, tuple[Any, list[bytes], list[int]]] = {}

    def flush(cid: int) -> None:
        conn, pays, logs = pending.pop(cid)
        if pays:
            log = np.asarray(logs, np.int64)
            put(_item(conn.topic, conn.msgtype, enc, log, Batch.from_payloads(pays, logs)))

    try:
        for c, ts, raw in _bag_messages(path, kind):
            entry = pending.setdefault(c.id, (c, [], []))
            entry[1].append(bytes(raw))
            entry[2].append(int(ts))
            if len(entry[1]) >= BAG_BATCH:
                flush(c.id)
    except ReaderError:
        raise
    except Exception as exc:
        why = f"({type(exc).__name__}: {exc})"
        problems.append(f"the bag could not be read to its end {redact(why)}")
    for cid in list(pending):
        flush(cid)
    return End("ros1-bag" if kind == "rosbag1" else "ros2-bag", {}, problems)


def _bag_messages(path: Source, kind: str) -> Iterator[tuple[Any, int, Any]]:
    """The wanted connections' messages of a bag (a local one, or a ROS 1 bag at a URL), in
    rosbags' order."""
    if is_url(path):
        from ftlog.io.remote import bag1_messages

        yield from bag1_messages(str(path), is_wanted)
        return
    with open_bag(Path(path), kind) as reader:
        want = {c.id for c in reader.connections if is_wanted(c.topic, c.msgtype)}
        for c, ts, raw in reader.messages():
            if c.id in want:
                yield c, ts, raw


def _kind(path: Source) -> str:
    if is_url(path):
        from ftlog.io.remote import kind_at

        return kind_at(str(path))
    return sniff(Path(path))


def can_stream(path: Source) -> bool:
    """Whether :func:`items` reads this recording (one MCAP file or one bag, local or at a
    URL)."""
    try:
        kind = _kind(path)
        if kind not in ("mcap", "a ROS 1 bag", "a ROS 2 bag folder"):
            return False
        if not is_url(path):
            return not any(Path(path).glob("*-wal"))
        from ftlog.storage.remote import listing

        return kind != "a ROS 2 bag folder" or not any(
            u.endswith("-wal") for u, _ in listing(str(path))
        )
    except (OSError, FtlogError):  # (a store out of reach: the analysis says what is wrong)
        return False


def items(path: Source) -> Iterator[Item | End]:
    """Every wanted batch of the recording in file order, then its :class:`End`.

    The file is read on a helper thread; an error there is raised here."""
    kind = _kind(path)
    q: queue.Queue[Item | End | BaseException] = queue.Queue(QUEUE_ITEMS)
    stop = threading.Event()

    def put(x: Item) -> None:
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return
            except queue.Full:
                continue
        raise _StoppedError

    def run() -> None:
        try:
            if kind == "mcap":
                end = _mcap(path, put)
            else:
                end = _bag(path, "rosbag1" if kind == "a ROS 1 bag" else "rosbag2", put)
            q.put(end)
        except _StoppedError:
            return
        except BaseException as exc:  # handed over to the reading side
            q.put(exc)

    th = threading.Thread(target=run, name="ftlog-reader", daemon=True)
    th.start()
    try:
        while True:
            x = q.get()
            if isinstance(x, BaseException):
                raise x
            yield x
            if isinstance(x, End):
                return
    finally:
        stop.set()
        while th.is_alive():
            with contextlib.suppress(queue.Empty):
                q.get(timeout=0.05)


class _StoppedError(Exception):
    """The reading side went away."""


def first_log_ns(path: Source) -> int | None:
    """The earliest log time a recording holds, from its first records (MCAP: the first
    chunk's or message's; a bag: its index or metadata), without reading it; None when that
    cannot be told cheaply (a ROS 2 bag folder at a URL)."""
    try:
        kind = _kind(path)
        if kind == "mcap":
            return _mcap_first_ns(_head(path))
        if is_url(path):
            from ftlog.io.remote import bag1_start_ns

            return bag1_start_ns(str(path)) if kind == "a ROS 1 bag" else None
        reader = open_bag(Path(path), "rosbag1" if kind == "a ROS 1 bag" else "rosbag2")
        with reader:
            return int(reader.start_time) if reader.message_count else None
    except Exception:  # any doubt: the file is opened with the first ones
        return None


#: how far into an MCAP :func:`first_log_ns` looks for its first chunk or message, bytes
FIRST_RECORD_BYTES = 1 << 20


def _head(path: Source) -> bytes:
    """The first :data:`FIRST_RECORD_BYTES` of a file or an object."""
    if is_url(path):
        from ftlog.storage.remote import RemoteObject

        return RemoteObject(str(path)).read(0, FIRST_RECORD_BYTES)
    with open(path, "rb") as f:
        return f.read(FIRST_RECORD_BYTES)


def _mcap_first_ns(head: bytes) -> int | None:
    pos = 8  # the magic
    while pos + 9 <= len(head):
        op = head[pos]
        (length,) = struct.unpack_from("<Q", head, pos + 1)
        body = pos + 9
        if op == OP_CHUNK and body + 8 <= len(head):
            return int(struct.unpack_from("<Q", head, body)[0])  # message_start_time
        if op == OP_MESSAGE and body + 14 <= len(head):
            return int(struct.unpack_from("<Q", head, body + 6)[0])  # after channel, sequence
        pos = body + length
    return None


def session_items(paths: list[Source]) -> Iterator[Item | End]:
    """:func:`items` of several files of one session, merged by log time, then one
    :class:`End` for them all.

    A file is opened (its reader thread started) once the merge reaches its first log time
    (:func:`first_log_ns`), so a session split into many files in time holds one or two
    open at once, and files recorded side by side (the wrench in one, the joints in
    another) are read together. Of the open files, the batch with the earliest log time
    goes first."""
    if len(paths) == 1:
        yield from items(paths[0])
        return
    starts = [first_log_ns(p) for p in paths]
    pending = sorted(range(len(paths)), key=lambda i: (starts[i] is not None, starts[i] or 0))
    streams: dict[int, Iterator[Item | End]] = {}
    ends: dict[int, End] = {}
    heap: list[tuple[int, int, int, Item]] = []
    count = 0

    def advance(i: int) -> None:
        nonlocal count
        x = next(streams[i])
        if isinstance(x, End):
            ends[i] = x
            del streams[i]
            return
        count += 1
        heapq.heappush(heap, (int(x.log_ns.min()) if len(x.log_ns) else -1, count, i, x))

    try:
        while pending or heap:
            while pending and (not heap or (starts[pending[0]] or -1) <= heap[0][0]):
                i = pending.pop(0)
                streams[i] = items(paths[i])
                advance(i)
            if heap:
                _, _, i, x = heapq.heappop(heap)
                yield x
                advance(i)
        end = _merged_end([ends[i] for i in range(len(paths))], paths)
    finally:
        for st in streams.values():
            st.close()  # type: ignore[attr-defined]  # their threads stop
    yield end


def _merged_end(ends: list[End], paths: list[Source]) -> End:
    """The files' ends as the session's, as :func:`ftlog.io.session.merge_raw` pools them."""
    metadata: dict[str, dict[str, str]] = {}
    for e in ends:
        metadata.update(e.metadata)
    names = [redact(str(p)) for p in paths]
    problems = [f"{p}: {x}" for e, p in zip(ends, names, strict=True) for x in e.problems]
    partial = "; ".join(f"{p}: {e.partial}" for e, p in zip(ends, names, strict=True) if e.partial)
    return End("+".join(sorted({e.fmt for e in ends})), metadata, problems, partial or None)


@dataclass
class Buffer:
    """The decoded batches of the wrench and joint topics not yet behind every window."""

    items: dict[str, list[Item]] = field(default_factory=dict)
    frontier: dict[str, int] = field(default_factory=dict)  # greatest log time seen per topic

    def add(self, it: Item) -> None:
        self.items.setdefault(it.topic, []).append(it)
        if len(it.log_ns):
            self.frontier[it.topic] = max(self.frontier.get(it.topic, 0), int(it.log_ns.max()))

    def drop_before(self, t_ns: int) -> None:
        """Forget the batches whose every stamp is before ``t_ns``."""
        for k, lst in self.items.items():
            self.items[k] = [it for it in lst if it.hi_ns >= t_ns]

    def raw(self, path: str, fmt: str, topics: list[str], lo_ns: int, hi_ns: int) -> RawSession:
        """The batches of ``topics`` that reach into ``[lo_ns, hi_ns)``, as a session."""
        out: dict[str, RawTopic] = {}
        for tp in topics:
            sel = [it for it in self.items.get(tp, []) if it.hi_ns >= lo_ns and it.lo_ns < hi_ns]
            if not sel:
                continue
            rt = RawTopic(tp, sel[0].type, sel[0].encoding)
            rt.log_ns = [it.log_ns for it in sel]
            rt.decoded = [it.decoded for it in sel if it.decoded is not None]
            out[tp] = rt
        return RawSession(path, fmt, out)
