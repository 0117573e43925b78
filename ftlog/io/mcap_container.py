"""A bounded, streaming MCAP container reader with a vectorized path through chunks.

The file is memory-mapped and walked record by record from the start, so a file without a
summary, without indexes, or cut short by a crash is read as far as it goes. For a chunk,
the message index records that follow it give every message's offset: the message headers
and payload positions of a channel are then gathered with numpy, without a Python step per
message. A chunk without message indexes (or holding a channel not seen before) is walked
record by record instead.

Every length is checked against the bytes that remain and a per-record limit, a chunk's
declared uncompressed size against a budget before it is decompressed, decompression is
bounded by that size, CRCs are checked when the writer set them, and an unknown compression
is refused: a damaged chunk is skipped and counted, and the rest of the file is read.
"""

from __future__ import annotations

import mmap
import struct
import threading
import zlib
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.batch import Batch
from ftlog.io.sniff import MCAP_MAGIC
from ftlog.parallel import threads

__all__ = [
    "MAX_CHUNK",
    "MAX_RATIO",
    "MAX_RECORD",
    "OP_ATTACHMENT",
    "OP_CHANNEL",
    "OP_CHUNK",
    "OP_DATA_END",
    "OP_FOOTER",
    "OP_HEADER",
    "OP_MESSAGE",
    "OP_MESSAGE_INDEX",
    "OP_METADATA",
    "OP_SCHEMA",
    "READ_AHEAD",
    "READ_AHEAD_MAX",
    "ChannelInfo",
    "McapFormatError",
    "McapScanner",
    "RecordCursor",
    "ScanResult",
    "scan_mcap",
    "skip_reason",
]

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_METADATA, OP_DATA_END = 7, 9, 12, 15

#: The largest record accepted (bytes).
MAX_RECORD = 512 * 1024 * 1024
#: The largest uncompressed chunk accepted (bytes).
MAX_CHUNK = 512 * 1024 * 1024
#: The largest compression ratio accepted for a chunk (real recordings are below 20).
MAX_RATIO = 1000
#: Chunks decompressed ahead of the one being decoded, each on its own helper thread.
READ_AHEAD = 2
#: Chunks up to this size are decompressed ahead (memory: READ_AHEAD + 1 chunks at once).
READ_AHEAD_MAX = 64 * 1024 * 1024


class McapFormatError(ReaderError):
    """A record of the file cannot be parsed."""


@dataclass
class ChannelInfo:
    """A channel with its schema (name "" for schemaless)."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str = ""
    schema_encoding: str = ""
    schema_data: bytes = b""


@dataclass
class ScanResult:
    """What a scan found.

    ``batches`` holds payloads of the wanted channels; ``log_ns`` the log times of every
    channel's messages (for counts, rates and gaps); ``problems`` one line per loss.
    """

    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    batches: dict[int, list[Batch]] = field(default_factory=dict)
    log_ns: dict[int, list[NDArray[np.int64]]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    attachments: int = 0
    chunks: int = 0
    bad_chunks: int = 0
    truncated_at: int | None = None
    bytes_read: int = 0
    file_size: int = 0


class RecordCursor:
    """Bounded little-endian reads inside one record's content: ``buf[pos:end]`` (anything
    :mod:`struct` reads: bytes, memoryview, mmap), ``pos`` advancing; a read past ``end``
    raises :class:`McapFormatError`."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: Any, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def need(self, n: int) -> None:
        if n < 0 or self.pos + n > self.end:
            raise McapFormatError("record field runs past the record")

    def u16(self) -> int:
        self.need(2)
        v = int(struct.unpack_from("<H", self.buf, self.pos)[0])
        self.pos += 2
        return v

    def u32(self) -> int:
        self.need(4)
        v = int(struct.unpack_from("<I", self.buf, self.pos)[0])
        self.pos += 4
        return v

    def u64(self) -> int:
        self.need(8)
        v = int(struct.unpack_from("<Q", self.buf, self.pos)[0])
        self.pos += 8
        return v

    def raw(self, n: int) -> bytes:
        self.need(n)
        v = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return v

    def string(self) -> str:
        try:
            return self.raw(self.u32()).decode("utf-8")
        except UnicodeDecodeError:
            raise McapFormatError("string is not UTF-8") from None

    def str_map(self) -> dict[str, str]:
        n = self.u32()
        self.need(n)
        end = self.pos + n
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out


_LOCAL = threading.local()  # one zstd decompressor per thread (they are not thread-safe)


def _decompress(kind: str, data: memoryview, size: int) -> NDArray[np.uint8]:
    """Decompress a chunk's records; never more than ``size`` bytes are produced."""
    if kind == "":
        raw: Any = data
    elif kind == "zstd":
        dec = getattr(_LOCAL, "zstd", None)
        if dec is None:
            import zstandard

            dec = _LOCAL.zstd = zstandard.ZstdDecompressor()
        raw = dec.decompress(data, max_output_size=size)
    elif kind == "lz4":
        import lz4.frame

        lz = lz4.frame.LZ4FrameDecompressor()
        raw = lz.decompress(data, max_length=size)
        if not lz.eof:
            raise McapFormatError("lz4 chunk longer than its declared uncompressed size")
    else:
        raise McapFormatError(f"unknown chunk compression {kind!r}")
    if len(raw) != size:
        raise McapFormatError(f"chunk decompresses to {len(raw)} bytes, declared {size}")
    return np.frombuffer(raw, np.uint8)


def _inflate(kind: str, data: memoryview, size: int, crc: int) -> NDArray[np.uint8]:
    """A chunk's records, decompressed and checked against the chunk's CRC (0: none)."""
    nbuf = _decompress(kind, data, size)
    if crc and zlib.crc32(memoryview(nbuf.data)[:size]) != crc:
        raise McapFormatError("chunk CRC mismatch")
    return nbuf


def _headers(
    cid: int, ent: NDArray[np.int64], nbuf: NDArray[np.uint8], n: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Offsets, record lengths and log times of one channel's messages in a chunk of
    ``n`` bytes, from its message index, checked against the records themselves."""
    off = ent[:, 1]
    if len(off) > 1 and not bool((np.diff(off) > 0).all()):
        off = np.sort(off)
    if len(off) == 0:
        return off, off, off
    if off[0] < 0 or off[-1] + 31 > n:
        raise McapFormatError("message index points outside its chunk")
    # the 31-byte record headers in one gather: opcode, length, channel, sequence, log time
    hdr = np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(nbuf, 31)[off])
    if not (hdr[:, 0] == OP_MESSAGE).all():
        raise McapFormatError("message index does not point at a message")
    k = len(off)

    def field(at: int, dtype: str) -> NDArray[np.generic]:
        """One little-endian field of every header, as a strided (unaligned) view."""
        return np.ndarray((k,), dtype, hdr, at, (31,))

    length = field(1, "<u8").astype(np.int64)
    if ((length < 22) | (off + 9 + length > n)).any():
        raise McapFormatError("indexed message runs past its chunk")
    if not (field(9, "<u2") == cid).all():
        raise McapFormatError("message index names another channel")
    log = field(15, "<u8").astype(np.int64)
    return off, length, log


#: A chunk opened: its records, the message headers per channel, where its indexes end, and
#: the batches already decoded (channel, batch, result) per channel.
_Opened = tuple[
    NDArray[np.uint8],
    dict[int, tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]],
    int,
    dict[int, tuple["ChannelInfo", Batch, Any]],
]


class _ChunkHead:
    """The fields of a chunk record before its compressed records."""

    __slots__ = ("clen", "crc", "data_pos", "kind", "usize")

    def __init__(self, c: RecordCursor) -> None:
        c.u64()  # message start time
        c.u64()  # message end time
        self.usize = c.u64()
        self.crc = c.u32()
        self.kind = c.string()
        self.clen = c.u64()
        c.need(self.clen)
        self.data_pos = c.pos
        if self.usize > MAX_CHUNK:
            raise McapFormatError(
                f"chunk declares {self.usize} bytes uncompressed, over the {MAX_CHUNK}-byte budget"
            )
        if self.kind not in ("", "zstd", "lz4"):
            raise McapFormatError(f"unknown chunk compression {self.kind!r}")
        if self.kind and self.usize > max(MAX_RATIO * self.clen, 1 << 24):
            raise McapFormatError(
                f"chunk would inflate {self.usize // max(self.clen, 1)}× (over the "
                f"{MAX_RATIO}× accepted): a decompression bomb?"
            )


class McapScanner:
    """The walk of an MCAP file's records (:func:`scan_mcap`), and the record and chunk
    reading that :mod:`ftlog.io.mcap_ranged` drives on the ranges it fetches.

    Parameters
    ----------
    buf : bytes, memoryview or mmap
        The file (or a fetched range of it).
    size : int
        Its length in bytes.
    want, progress, sink, predecode
        As :func:`scan_mcap`'s.

    Attributes
    ----------
    res : ScanResult
        What the walk found so far.
    top_msgs : dict of int to list of (int, int, int)
        Messages outside chunks per channel: (payload offset, length, log time ns).
    """

    def __init__(
        self,
        buf: Any,
        size: int,
        want: Callable[[ChannelInfo], bool],
        progress: Callable[[int, int], None] | None,
        sink: Callable[[ChannelInfo, Batch, Any], bool] | None = None,
        predecode: Callable[[ChannelInfo, Batch], Any] | None = None,
    ) -> None:
        self.sink, self.predecode = sink, predecode
        self.buf, self.size, self.want = buf, size, want
        self.res = ScanResult(file_size=size)
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.progress = progress
        self.top_msgs: dict[int, list[tuple[int, int, int]]] = {}
        self.np_file = np.frombuffer(buf, np.uint8)
        self.view = memoryview(buf)
        self.pool: ThreadPoolExecutor | None = None  # set by run() for the read-ahead
        self.ahead: dict[int, Future[_Opened]] = {}  # chunk body offset: being opened
        self.scan = 0  # where the look-ahead has reached
        #: keep the log times of the batches the sink consumes (False: a stream, whose
        #: consumer counts them itself, holds nothing per message)
        self.keep_log = True

    # -- records shared by the data section and chunks
    def schema(self, c: RecordCursor) -> None:
        sid = c.u16()
        name = c.string()
        enc = c.string()
        data = c.raw(c.u32())
        self.schemas[sid] = (name, enc, data)

    def channel(self, c: RecordCursor) -> None:
        cid = c.u16()
        sid = c.u16()
        topic = c.string()
        menc = c.string()
        name, senc, data = self.schemas.get(sid, ("", "", b""))
        if cid not in self.res.channels:
            self.res.channels[cid] = ChannelInfo(cid, topic, menc, name, senc, data)
            self.res.log_ns.setdefault(cid, [])
            if self.want(self.res.channels[cid]):
                self.res.batches.setdefault(cid, [])

    def add_batch(self, cid: int, batch: Batch, pre: Any = None) -> None:
        """A batch of channel ``cid``'s messages: to the sink (``pre``: its predecoded
        result), else kept when the channel is wanted; its log times counted."""
        if cid not in self.res.channels:
            return
        if cid in self.res.batches:
            if self.sink is not None and self.sink(self.res.channels[cid], batch, pre):
                if self.keep_log:
                    self.res.log_ns[cid].append(batch.log_ns)
                return  # consumed: the chunk's buffer is not kept
            self.res.batches[cid].append(batch)
        self.res.log_ns[cid].append(batch.log_ns)

    # -- chunks
    def walk_records(self, buf: Any, start: int, end: int, nbuf: NDArray[np.uint8]) -> None:
        # buf: anything struct can read (bytes, memoryview, mmap)
        """Record-by-record walk (schemas, channels and messages) of ``buf[start:end]``."""
        pos = start
        msgs: dict[int, list[tuple[int, int, int]]] = {}
        while pos + 9 <= end:
            op = buf[pos]
            length = int(struct.unpack_from("<Q", buf, pos + 1)[0])
            body = pos + 9
            if length > end - body:
                raise McapFormatError("record runs past the end of its chunk")
            c = RecordCursor(buf, body, body + length)
            if op == OP_MESSAGE:
                if length < 22:
                    raise McapFormatError("message record shorter than its header")
                cid = int(struct.unpack_from("<H", buf, body)[0])
                log = int(struct.unpack_from("<Q", buf, body + 6)[0])
                msgs.setdefault(cid, []).append((body + 22, length - 22, log))
            elif op == OP_SCHEMA:
                self.schema(c)
            elif op == OP_CHANNEL:
                self.channel(c)
            pos = body + length
        for cid, rows in msgs.items():
            arr = np.array(rows, np.int64).reshape(-1, 3)
            self.add_batch(cid, Batch(nbuf, arr[:, 0], arr[:, 1], arr[:, 2]))

    def message_indexes(self, pos: int) -> tuple[dict[int, NDArray[np.int64]], int]:
        """The message index records from ``pos`` on (those after a chunk): entries per
        channel, and where they end."""
        indexes: dict[int, NDArray[np.int64]] = {}
        while pos + 9 <= self.size and self.buf[pos] == OP_MESSAGE_INDEX:
            length = int(struct.unpack_from("<Q", self.buf, pos + 1)[0])
            if length > self.size - pos - 9 or length < 6:
                break
            cid = int(struct.unpack_from("<H", self.buf, pos + 9)[0])
            n = int(struct.unpack_from("<I", self.buf, pos + 11)[0])
            if n % 16 or n > length - 6:
                break
            entries = np.frombuffer(self.buf, "<u8", n // 8, pos + 15).astype(np.int64)
            indexes[cid] = entries.reshape(-1, 2)
            pos += 9 + length
        return indexes, pos

    def _open(self, head: _ChunkHead, end: int) -> _Opened:
        """Everything of a chunk that needs no scanner state: its records decompressed and
        checked, the message indexes after it (from ``end``) and the message headers they
        point at (run on a helper thread for the chunks ahead)."""
        nbuf = _inflate(
            head.kind, self.view[head.data_pos : head.data_pos + head.clen], head.usize, head.crc
        )
        indexes, after = self.message_indexes(end)
        heads = {cid: _headers(cid, ent, nbuf, head.usize) for cid, ent in indexes.items()}
        pre: dict[int, tuple[ChannelInfo, Batch, Any]] = {}
        if self.predecode is not None:
            # channels already known (declared before this chunk) are decoded here too
            for cid, (m_off, m_len, m_log) in heads.items():
                ch = self.res.channels.get(cid)
                if ch is not None and cid in self.res.batches and len(m_off):
                    b = Batch(nbuf, m_off + 31, m_len - 22, m_log)
                    pre[cid] = (ch, b, self.predecode(ch, b))
        return nbuf, heads, after, pre

    def _submit(self, head: _ChunkHead, end: int) -> Future[_Opened]:
        if self.pool is None:
            fut: Future[_Opened] = Future()
            try:
                fut.set_result(self._open(head, end))
            except Exception as exc:
                fut.set_exception(exc)
            return fut
        return self.pool.submit(self._open, head, end)

    def _prefetch(self, pos: int) -> None:
        """Keep the next ``READ_AHEAD`` chunks from ``pos`` on (those that are there and
        sound) decompressing in the background while this one is decoded: decompression and
        CRC let go of the interpreter, so the helper threads and the decoding overlap."""
        if self.pool is None:
            return
        scan = max(pos, self.scan)
        while len(self.ahead) < READ_AHEAD and scan + 9 <= self.size:
            op = self.buf[scan]
            length = int(struct.unpack_from("<Q", self.buf, scan + 1)[0])
            if length > self.size - scan - 9 or length > MAX_RECORD:
                break
            if op == OP_CHUNK:
                try:
                    head = _ChunkHead(RecordCursor(self.buf, scan + 9, scan + 9 + length))
                except (McapFormatError, struct.error, ValueError):
                    break  # the main walk meets it and reports it
                if head.usize > READ_AHEAD_MAX:
                    break  # a huge chunk: one at a time
                self.ahead[scan + 9] = self._submit(head, scan + 9 + length)
            elif op not in (OP_MESSAGE_INDEX,):
                break  # only chunks and their indexes are looked ahead through
            scan += 9 + length
        self.scan = scan

    def chunk(self, c: RecordCursor, next_pos: int) -> int:
        """Read a chunk and the message indexes after it; returns where reading goes on."""
        body = c.pos
        fut = self.ahead.pop(body, None)
        head = _ChunkHead(c)
        usize = head.usize
        if fut is None:
            fut = self._submit(head, next_pos)
        self._prefetch(next_pos)  # the look-ahead walks past this chunk's index records
        nbuf, heads, pos, pre = fut.result()
        data = memoryview(nbuf.data)[:usize]
        if heads:
            covered = sum(int(h[1].sum()) + 9 * len(h[1]) for h in heads.values())
            if covered != usize:  # schema/channel records (or unindexed messages) in between
                self.walk_gaps(data, heads)
            for cid, (m_off, m_len, m_log) in heads.items():
                if cid not in self.res.channels or not len(m_off):
                    continue
                done = pre.get(cid)
                if done is not None and done[0] is self.res.channels[cid]:
                    self.add_batch(cid, done[1], done[2])
                else:
                    self.add_batch(cid, Batch(nbuf, m_off + 31, m_len - 22, m_log))
        else:
            self.walk_records(data, 0, usize, nbuf)
        self.res.chunks += 1
        return pos

    def walk_gaps(
        self, data: memoryview, heads: Mapping[int, tuple[NDArray[np.int64], ...]]
    ) -> None:
        """Walk only the stretches of a chunk that its message indexes do not cover: the
        schema and channel records (and the messages of any channel without an index)."""
        off = np.concatenate([h[0] for h in heads.values()])
        order = np.argsort(off, kind="stable")
        off = off[order]
        ends = off + 9 + np.concatenate([h[1] for h in heads.values()])[order]
        n = len(data)
        starts = np.concatenate(([0], ends))
        nexts = np.concatenate((off, [n]))
        if (starts > nexts).any():
            raise McapFormatError("indexed messages overlap")
        nbuf = np.frombuffer(data, np.uint8)
        for a, b in zip(starts[starts < nexts], nexts[starts < nexts], strict=True):
            self.walk_records(data, int(a), int(b), nbuf)

    # -- the data section
    def run(self) -> ScanResult:
        """Walk the file; chunks are decompressed ahead, on helper threads (when ftlog
        may use more than one, see :mod:`ftlog.parallel`)."""
        if threads() < 2:
            return self._walk()
        with ThreadPoolExecutor(max_workers=READ_AHEAD, thread_name_prefix="ftlog-inflate") as pool:
            self.pool = pool
            try:
                return self._walk()
            finally:
                self.pool, self.ahead = None, {}

    def _walk(self) -> ScanResult:
        buf, size, res = self.buf, self.size, self.res
        if size < 8 or bytes(buf[:8]) != MCAP_MAGIC:
            raise McapFormatError("no MCAP magic at the start")
        pos = 8
        last_report = 0
        while True:
            if pos + 9 > size:
                if pos < size or not _ends_with_magic(buf, size):
                    res.truncated_at = pos
                break
            op = buf[pos]
            length = int(struct.unpack_from("<Q", buf, pos + 1)[0])
            body = pos + 9
            if length > size - body:
                res.truncated_at = pos
                break
            if length > MAX_RECORD:
                res.problems.append(
                    f"record at byte {pos} declares {length} bytes, over the "
                    f"{MAX_RECORD}-byte limit; reading stops there"
                )
                res.truncated_at = pos
                break
            nxt = body + length
            c = RecordCursor(buf, body, nxt)
            try:
                if op == OP_CHUNK:
                    nxt = self.chunk(c, nxt)
                elif op == OP_MESSAGE:
                    if length < 22:
                        raise McapFormatError("message record shorter than its header")
                    cid = int(struct.unpack_from("<H", buf, body)[0])
                    log = int(struct.unpack_from("<Q", buf, body + 6)[0])
                    self.top_msgs.setdefault(cid, []).append((body + 22, length - 22, log))
                elif op == OP_SCHEMA:
                    self.schema(c)
                elif op == OP_CHANNEL:
                    self.channel(c)
                elif op == OP_METADATA:
                    name = c.string()
                    res.metadata[name] = c.str_map()
                elif op == OP_ATTACHMENT:
                    res.attachments += 1
                elif op in (OP_DATA_END, OP_FOOTER):
                    break
            except (McapFormatError, struct.error, ValueError, MemoryError) as exc:
                what = "chunk" if op == OP_CHUNK else f"record (opcode {op:#x})"
                if op == OP_CHUNK:
                    res.bad_chunks += 1
                res.problems.append(f"{what} at byte {pos} skipped: {skip_reason(exc)}")
            except Exception as exc:  # decompressors raise their own types
                if op != OP_CHUNK:
                    raise
                res.bad_chunks += 1
                res.problems.append(f"chunk at byte {pos} skipped: {skip_reason(exc)}")
            pos = nxt
            if pos - last_report > 64 * 1024 * 1024:
                if self.progress:
                    self.progress(pos, size)
                if hasattr(buf, "madvise") and self.sink is not None:
                    # what has been read is no longer needed in memory (payloads were decoded)
                    page = mmap.PAGESIZE
                    buf.madvise(mmap.MADV_DONTNEED, 0, (pos // page) * page)
                last_report = pos
        for cid, rows in self.top_msgs.items():
            arr = np.array(rows, np.int64).reshape(-1, 3)
            self.add_batch(cid, Batch(self.np_file, arr[:, 0], arr[:, 1], arr[:, 2]))
        res.bytes_read = pos
        return res


def skip_reason(exc: BaseException) -> str:
    """Why a record was skipped, for its problem line: a format error's own text, any other
    error's type and text."""
    text = str(exc) or type(exc).__name__
    return text if isinstance(exc, McapFormatError) else f"{type(exc).__name__}: {text}"


def _ends_with_magic(buf: Any, size: int) -> bool:
    return size >= 16 and bytes(buf[size - 8 : size]) == MCAP_MAGIC


def scan_mcap(
    path: str | Path,
    want: Callable[[ChannelInfo], bool],
    progress: Callable[[int, int], None] | None = None,
    sink: Callable[[ChannelInfo, Batch, Any], bool] | None = None,
    predecode: Callable[[ChannelInfo, Batch], Any] | None = None,
    keep_log: bool = True,
) -> ScanResult:
    """Scan an MCAP file; keep the payloads of the channels ``want`` accepts.

    ``sink``, when given, sees every batch of a wanted channel first, in file order; a batch
    it returns True for is consumed (decoded on the spot) and not kept, so memory stays
    bounded by a few chunks (and the mapping's pages already read are released).
    ``predecode``, when given, is a pure function that the helper threads call on the batches
    of chunks ahead (of channels already declared); its result is the sink's third argument
    (None where it did not run). ``keep_log=False``: the log times of the batches the sink
    consumes are not kept in the result either.

    The file is opened read-only and memory-mapped; the payload buffers of the result may
    point into the mapping, which stays open as long as they live.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            size = p.stat().st_size
            if size == 0:
                raise McapFormatError(f"{p}: empty file")
            buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            if hasattr(buf, "madvise"):
                buf.madvise(mmap.MADV_SEQUENTIAL)
    except OSError as exc:
        raise ReaderError(f"{p}: cannot open: {exc.strerror or exc}") from None
    try:
        sc = McapScanner(buf, size, want, progress, sink, predecode)
        sc.keep_log = keep_log
        return sc.run()
    except McapFormatError as exc:
        raise ReaderError(f"{p}: {exc}") from None
