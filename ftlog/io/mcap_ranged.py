"""An MCAP object in a store, read by its summary: the footer, the summary section (schemas,
channels, chunk indexes, metadata and attachment indexes) first, then only the chunks that
hold a wanted channel, with the message indexes after them, and of the other chunks only
their message indexes (the log times of every topic, for counts, rates and gaps).

Chunks go through :class:`ftlog.io.mcap_container.McapScanner`'s own chunk reading (its checks,
its bulk message gathering, its sink), one fetched chunk at a time, so the result is the
scan of the local file's; ranges are read several at once (:meth:`RemoteObject.fetch`).
An object with no summary, no chunk index or no footer (a recording cut short) is not read
here (:func:`scan_object` returns None): the caller falls back to one streaming pass.
"""

from __future__ import annotations

import itertools
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftlog.io.batch import Batch
from ftlog.io.mcap_container import (
    MAX_RECORD,
    OP_CHANNEL,
    OP_CHUNK,
    OP_FOOTER,
    OP_METADATA,
    OP_SCHEMA,
    ChannelInfo,
    McapFormatError,
    McapScanner,
    RecordCursor,
    ScanResult,
    skip_reason,
)
from ftlog.io.sniff import MCAP_MAGIC
from ftlog.storage.remote import RemoteObject

OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_METADATA_INDEX = 8, 10, 13
FOOTER_BYTES = 9 + 20 + 8  # the footer record and the closing magic
#: the summary is read with the footer when it is at most this long (one read, not two)
TAIL_GUESS = 64 << 10
#: progress is reported each time this many more bytes were read
REPORT_EVERY = 16 << 20


@dataclass
class _ChunkIndex:
    start: int
    length: int
    channels: dict[int, int]  # channel id: its message index's offset
    index_length: int


def _summary(obj: RemoteObject) -> tuple[bytes, bytes, int] | None:
    """The summary section, the object's tail read with it and where that starts, or None
    (no footer, no summary)."""
    size = obj.size
    if size < 8 + FOOTER_BYTES:
        return None
    tail = obj.read(max(8, size - TAIL_GUESS), size)
    base = size - len(tail)
    foot = tail[len(tail) - FOOTER_BYTES :]
    if foot[-8:] != MCAP_MAGIC or foot[0] != OP_FOOTER:
        return None
    summary_start = int(struct.unpack_from("<Q", foot, 9)[0])
    footer_pos = size - FOOTER_BYTES
    if not 8 <= summary_start < footer_pos or footer_pos - summary_start > MAX_RECORD:
        return None
    if summary_start >= base:
        return tail[summary_start - base : footer_pos - base], tail, base
    # a longer summary: the rest of it, before the tail already read
    return obj.read(summary_start, base) + tail[: footer_pos - base], tail, base


def scan_object(
    obj: RemoteObject,
    want: Callable[[ChannelInfo], bool],
    progress: Callable[[int, int], None] | None = None,
    sink: Callable[[ChannelInfo, Batch, Any], bool] | None = None,
    predecode: Callable[[ChannelInfo, Batch], Any] | None = None,
    keep_log: bool = True,
    counts: bool = True,
) -> ScanResult | None:
    """:func:`ftlog.io.mcap_container.scan_mcap` of a remote object by ranged reads (the
    same arguments, the same result), or None when it has no usable summary.

    The chunks are read in file order, :data:`~ftlog.storage.remote.IN_FLIGHT` ranges at
    once, each handed to the sink once fetched (memory: the ranges in flight). ``counts``
    False: the chunks no wanted channel is in are not read at all (a stream, which counts
    only the topics it reads, needs not their message indexes)."""
    found = _summary(obj)
    if found is None:
        return None
    summ, tail, base = found
    sc = McapScanner(b"", 0, want, None, sink, predecode)
    sc.keep_log = keep_log
    res = sc.res
    res.file_size = obj.size
    chunks: list[_ChunkIndex] = []
    metas: list[tuple[int, int]] = []
    pos = 0
    try:
        while pos + 9 <= len(summ):
            op = summ[pos]
            length = int(struct.unpack_from("<Q", summ, pos + 1)[0])
            body, nxt = pos + 9, pos + 9 + length
            if nxt > len(summ):
                return None
            c = RecordCursor(summ, body, nxt)
            if op == OP_SCHEMA:
                sc.schema(c)
            elif op == OP_CHANNEL:
                sc.channel(c)
            elif op == OP_CHUNK_INDEX:
                c.u64()  # message start time
                c.u64()  # message end time
                start, clen = c.u64(), c.u64()
                n = c.u32()
                c.need(n)
                offsets = {}
                for _ in range(n // 10):
                    cid = c.u16()
                    offsets[cid] = c.u64()
                chunks.append(_ChunkIndex(start, clen, offsets, c.u64()))
            elif op == OP_METADATA_INDEX:
                off, mlen = c.u64(), c.u64()
                metas.append((off, off + mlen))
            elif op == OP_ATTACHMENT_INDEX:
                res.attachments += 1
            pos = nxt
    except (McapFormatError, struct.error, ValueError):
        return None
    if not chunks or not res.channels:
        return None  # messages outside chunks, or no channel declared: one streaming pass
    chunks.sort(key=lambda ch: ch.start)
    ranges: list[tuple[int, int]] = []
    whole: dict[int, bool] = {}
    for ch in chunks:
        end = ch.start + ch.length + ch.index_length
        if end > obj.size or ch.start < 8:
            return None
        # a chunk without message indexes names no channel: read it to know
        need = not ch.channels or any(cid in res.batches for cid in ch.channels)
        if need:
            ranges.append((ch.start, end))
            whole[ch.start] = True
        elif ch.index_length and counts:
            ranges.append((ch.start + ch.length, end))
            whole[ch.start + ch.length] = False
    if progress:
        progress(obj.bytes_read, obj.size)
    reported = obj.bytes_read
    for a, b in metas:
        _metadata(obj.read(a, b), res)
    # what the tail already read holds is taken from it (a short recording: all of it)
    ends = dict(ranges)
    fetched = (
        (a, data if ends[a] <= base else memoryview(bytes(data) + tail[: ends[a] - base]))
        for a, data in obj.fetch([(a, min(b, base)) for a, b in ranges if a < base])
    )
    held = ((a, memoryview(tail)[a - base : b - base]) for a, b in ranges if a >= base)
    for start, data in itertools.chain(fetched, held):
        if whole[start]:
            _chunk(sc, data, start)
        else:
            _index_only(sc, data)
        if progress and obj.bytes_read - reported >= REPORT_EVERY:
            progress(obj.bytes_read, obj.size)
            reported = obj.bytes_read
    for cid, rows in sc.top_msgs.items():  # none in a chunked file; kept as the scan does
        arr = np.array(rows, np.int64).reshape(-1, 3)
        sc.add_batch(cid, Batch(sc.np_file, arr[:, 0], arr[:, 1], arr[:, 2]))
    res.bytes_read = obj.bytes_read
    return res


def _metadata(rec: bytes, res: ScanResult) -> None:
    if len(rec) < 9 or rec[0] != OP_METADATA:
        res.problems.append("a metadata index points at no metadata record; skipped")
        return
    try:
        c = RecordCursor(rec, 9, len(rec))
        name = c.string()
        res.metadata[name] = c.str_map()
    except (McapFormatError, struct.error) as exc:
        res.problems.append(f"metadata record skipped: {skip_reason(exc)}")


def _use(sc: McapScanner, data: memoryview) -> None:
    """Point the scanner at one fetched range (a chunk and its indexes, or the indexes)."""
    sc.buf, sc.size, sc.view = data, len(data), data
    sc.np_file = np.frombuffer(data, np.uint8)
    sc.scan, sc.ahead = 0, {}


def _chunk(sc: McapScanner, data: memoryview, at: int) -> None:
    """A chunk record and the message indexes after it, as the file scan reads it (a
    damaged chunk is skipped and counted, with its offset in the object)."""
    _use(sc, data)
    try:
        if len(data) < 9 or data[0] != OP_CHUNK:
            raise McapFormatError("the chunk index points at no chunk")
        length = int(struct.unpack_from("<Q", data, 1)[0])
        if length > len(data) - 9:
            raise McapFormatError("chunk runs past its indexed length")
        sc.chunk(RecordCursor(data, 9, 9 + length), 9 + length)
    except Exception as exc:  # the scan's own handling: decompressors raise their own types
        sc.res.bad_chunks += 1
        sc.res.problems.append(f"chunk at byte {at} skipped: {skip_reason(exc)}")


def _index_only(sc: McapScanner, data: memoryview) -> None:
    """The message indexes of a chunk no wanted channel is in: their log times only."""
    _use(sc, data)
    indexes, _ = sc.message_indexes(0)
    for cid, ent in indexes.items():
        if cid in sc.res.channels and len(ent):
            sc.res.log_ns[cid].append(ent[np.argsort(ent[:, 1], kind="stable"), 0])
