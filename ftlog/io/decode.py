"""Bulk decoding of WrenchStamped and JointState, in ROS 2 CDR and ROS 1 encodings.

A message's *layout* says where its stamp and its float64 arrays are and which bytes may
differ from one message to the next (stamp, ROS 1 sequence number, array values); every
other byte (encapsulation header, frame_id, joint names, array lengths, padding) is
structure. Messages of a topic are grouped by length; the first of a group is parsed fully
(the general decoder) to get its layout, and every message of the group whose structural
bytes equal the first one's shares that layout provably, so its values are gathered with
numpy for the whole group at once. Any other message is parsed on its own. CDR alignment
counts from after the 4-byte encapsulation header; either endianness is accepted.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.batch import Batch

__all__ = [
    "LAYOUTS",
    "DecodeError",
    "Decoded",
    "FieldReader",
    "Layout",
    "combine",
    "decode_batch",
    "decode_string",
    "joint_layout_cdr",
    "joint_layout_ros1",
    "message_reader",
    "wrench_layout_cdr",
    "wrench_layout_ros1",
    "wrench_raw_layout_cdr",
    "wrench_raw_layout_ros1",
]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


class DecodeError(ReaderError):
    """A message's bytes do not decode as the type its channel declares."""


@dataclass
class Layout:
    """Where the values of one message are (byte offsets into the payload)."""

    length: int
    endian: str  # "<" or ">"
    stamp_off: int
    arrays: list[tuple[int, int]]  # (offset, count) of each float64 array
    varying: list[tuple[int, int]]  # (offset, size) of bytes that may differ between messages
    frame_id: str = ""
    names: tuple[str, ...] = ()


class FieldReader:
    """Sequential reads of a message's fields from ``buf[pos:]``, with byte order ``pre``
    (``"<"`` or ``">"``); ``base`` is where CDR alignment counts from (None: no alignment,
    ROS 1). A read past the end raises :class:`DecodeError`."""

    __slots__ = ("base", "buf", "end", "pos", "pre")

    def __init__(self, buf: bytes, pos: int, pre: str, base: int | None) -> None:
        self.buf, self.pos, self.pre, self.base, self.end = buf, pos, pre, base, len(buf)

    def align(self, n: int) -> None:
        """Skip to the next multiple of ``n`` bytes from ``base`` (CDR; nothing in ROS 1)."""
        if self.base is not None:
            rel = self.pos - self.base
            self.pos = self.base + (rel + n - 1) // n * n

    def take(self, fmt: str, size: int) -> int:
        """One integer field of ``size`` bytes (:mod:`struct` format ``fmt``), aligned."""
        self.align(size)
        if self.pos + size > self.end:
            raise DecodeError("message ends inside a field")
        v = struct.unpack_from(self.pre + fmt, self.buf, self.pos)[0]
        self.pos += size
        return int(v)

    def string(self) -> str:
        """A length-prefixed UTF-8 string (NUL-terminated in CDR)."""
        n = self.take("I", 4)
        cdr = self.base is not None
        if (cdr and n == 0) or self.pos + n > self.end:
            raise DecodeError("bad string length")
        raw = self.buf[self.pos : self.pos + (n - 1 if cdr else n)]
        if cdr and self.buf[self.pos + n - 1] != 0:
            raise DecodeError("CDR string without its terminating NUL")
        self.pos += n
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise DecodeError("string is not UTF-8") from None

    def f64_array(self, n: int) -> tuple[int, int]:
        """Skip ``n`` float64 values: their (offset, count) in the payload."""
        if n:
            self.align(8)
        if self.pos + 8 * n > self.end:
            raise DecodeError("message ends inside a float64 sequence")
        off = self.pos
        self.pos += 8 * n
        return off, n

    def count(self, elem: int) -> int:
        """A sequence's length, checked against the bytes left at ``elem`` bytes an
        element."""
        n = self.take("I", 4)
        if n * elem > self.end - self.pos:
            raise DecodeError("sequence longer than the message")
        return n


def _cdr(data: bytes) -> FieldReader:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise DecodeError("not a CDR message (bad encapsulation header)")
    return FieldReader(data, 4, "<" if data[1] == 1 else ">", 4)


def message_reader(data: bytes, encoding: str) -> FieldReader:
    """A reader at the first field of one payload: ``cdr`` (after its encapsulation header,
    in its byte order) or ``ros1`` (little-endian, unaligned)."""
    return _cdr(data) if encoding == "cdr" else FieldReader(data, 0, "<", None)


def _finish(r: FieldReader) -> None:
    if r.pos > r.end:
        raise DecodeError("message ends inside a field")


def _frame(r: FieldReader) -> str:
    """A wrench's ``frame_id`` as TF names it: ROS 1 drivers often write ``/ft_sensor``
    for the link ``ft_sensor`` (tf2 drops the leading slash too)."""
    return r.string().lstrip("/")


def wrench_layout_cdr(data: bytes) -> Layout:
    r = _cdr(data)
    stamp = r.pos
    r.take("i", 4)
    r.take("I", 4)
    frame = _frame(r)
    arr = r.f64_array(6)
    _finish(r)
    return Layout(len(data), r.pre, stamp, [arr], [(stamp, 8), (arr[0], 48)], frame)


def wrench_layout_ros1(data: bytes) -> Layout:
    r = FieldReader(data, 0, "<", None)
    r.take("I", 4)  # seq
    stamp = r.pos
    r.take("I", 4)
    r.take("I", 4)
    frame = _frame(r)
    arr = r.f64_array(6)
    _finish(r)
    return Layout(len(data), "<", stamp, [arr], [(0, 4), (stamp, 8), (arr[0], 48)], frame)


def wrench_raw_layout_cdr(data: bytes) -> Layout:
    """``geometry_msgs/Wrench``: no header, so no stamp (``stamp_off`` -1: the log time)."""
    r = _cdr(data)
    arr = r.f64_array(6)
    _finish(r)
    return Layout(len(data), r.pre, -1, [arr], [(arr[0], 48)])


def wrench_raw_layout_ros1(data: bytes) -> Layout:
    r = FieldReader(data, 0, "<", None)
    arr = r.f64_array(6)
    _finish(r)
    return Layout(len(data), "<", -1, [arr], [(arr[0], 48)])


def _joint_body(r: FieldReader, lay: Layout) -> Layout:
    n = r.count(4)
    names = tuple(r.string() for _ in range(n))
    arrays = [r.f64_array(r.count(8)) for _ in range(3)]
    _finish(r)
    lay.names = names
    lay.arrays = arrays
    lay.varying += [(off, 8 * k) for off, k in arrays if k]
    return lay


def joint_layout_cdr(data: bytes) -> Layout:
    r = _cdr(data)
    stamp = r.pos
    r.take("i", 4)
    r.take("I", 4)
    frame = r.string()
    return _joint_body(r, Layout(len(data), r.pre, stamp, [], [(stamp, 8)], frame))


def joint_layout_ros1(data: bytes) -> Layout:
    r = FieldReader(data, 0, "<", None)
    r.take("I", 4)
    stamp = r.pos
    r.take("I", 4)
    r.take("I", 4)
    frame = r.string()
    return _joint_body(r, Layout(len(data), "<", stamp, [], [(0, 4), (stamp, 8)], frame))


def decode_string(data: bytes, encoding: str) -> str:
    """A std_msgs/String payload."""
    return message_reader(data, encoding).string()


LAYOUTS: dict[tuple[str, str], Callable[[bytes], Layout]] = {
    ("wrench", "cdr"): wrench_layout_cdr,
    ("wrench", "ros1"): wrench_layout_ros1,
    ("wrench_raw", "cdr"): wrench_raw_layout_cdr,
    ("wrench_raw", "ros1"): wrench_raw_layout_ros1,
    ("joints", "cdr"): joint_layout_cdr,
    ("joints", "ros1"): joint_layout_ros1,
}


@dataclass
class Decoded:
    """Values of a batch, row k for message k.

    ``stamp_ns`` (N,) and ``ok`` (N,); ``arrays[j]`` (N, n_j) for a fixed-size type (the
    wrench: one array of 6), else per-row arrays in ``rows``; ``layout_id`` (N,) indexes
    ``layouts`` (frame ids, joint names).
    """

    stamp_ns: I64
    ok: NDArray[np.bool_]
    layout_id: I64
    layouts: list[Layout] = field(default_factory=list)
    values: list[list[F64]] = field(default_factory=list)  # per layout, per array: (N, n)


def _word_mask(lay: Layout, length: int, width: int) -> tuple[NDArray[np.uint64], I64]:
    """The structural bytes of a layout as 64-bit word masks: (masks, word columns)."""
    m = np.zeros(width, np.uint8)
    m[:length] = 0xFF
    for off, size in lay.varying:
        m[off : off + size] = 0
    words = m.view(np.uint64)
    cols = np.flatnonzero(words)
    return words[cols], cols


def _stamp_one(data: bytes, lay: Layout, ros1: bool) -> int:
    """The stamp of one message (the per-message path), ns; 0 for an unstamped type."""
    if lay.stamp_off < 0:
        return 0
    sec, nsec = struct.unpack_from(lay.endian + ("II" if ros1 else "iI"), data, lay.stamp_off)
    return int(sec) * 1_000_000_000 + int(nsec)


def decode_batch(batch: Batch | list[Batch], kind: str, encoding: str) -> Decoded:
    """Decode every message of ``batch`` (or of several, in order) as ``kind`` ("wrench" or
    "joints") in ``encoding`` ("cdr" or "ros1").

    Returns
    -------
    Decoded
        Row k is message k; ``values[layout][a]`` holds the a-th float array of the type for
        the rows of that layout (NaN elsewhere).
    """
    batches = batch if isinstance(batch, list) else [batch]
    layout_fn = LAYOUTS[(kind, encoding)]
    ros1 = encoding == "ros1"
    n = sum(len(b) for b in batches)
    stamp = np.zeros(n, np.int64)
    ok = np.zeros(n, bool)
    lid = np.full(n, -1, np.int64)
    layouts: list[Layout] = []
    keys: dict[tuple[object, ...], int] = {}
    vals: list[list[F64]] = []

    def layout_index(lay: Layout) -> int:
        key = _layout_key(lay)
        if key not in keys:
            keys[key] = len(layouts)
            layouts.append(lay)
            vals.append([np.full((n, k), np.nan) for _, k in lay.arrays])
        return keys[key]

    def slow(b: Batch, k: int, row: int) -> None:
        data = b.payload(k)
        try:
            lay = layout_fn(data)
        except DecodeError:
            return
        li = layout_index(lay)
        stamp[row] = _stamp_one(data, lay, ros1)
        for a, (off, cnt) in enumerate(lay.arrays):
            vals[li][a][row] = np.frombuffer(data, lay.endian + "f8", cnt, off)
        ok[row] = True
        lid[row] = li

    base = 0
    for b in batches:
        sizes = b.size
        uniq = sizes[:1] if len(sizes) and bool((sizes == sizes[0]).all()) else np.unique(sizes)
        for length in uniq:
            rows = np.flatnonzero(sizes == length).astype(np.int64)
            try:
                lay = layout_fn(b.payload(int(rows[0])))
            except DecodeError:
                lay = None
            if lay is None or len(rows) < 4:
                for k in rows:
                    slow(b, int(k), base + int(k))
                continue
            li = layout_index(lay)
            L = int(length)
            # rows are read as whole 8-byte words; payloads too close to the end of their
            # buffer for that go through the per-message path
            W = (L + 7) // 8 * 8
            fits = b.start[rows] + W <= len(b.buf)
            if not fits.all():
                for k in rows[~fits]:
                    slow(b, int(k), base + int(k))
                rows = rows[fits]
                if rows.size == 0:
                    continue
            block = b.block(rows, W)  # (n, W), contiguous: one gather per group
            n_rows = len(rows)
            if int(rows[-1] - rows[0]) == n_rows - 1:
                out: slice | I64 = slice(base + int(rows[0]), base + int(rows[-1]) + 1)
            else:
                out = rows + base

            def strided(off: int, dtype: str, cols: int) -> NDArray[np.generic]:
                """Column view of ``cols`` values at byte ``off`` of every row (unaligned)."""
                dt = np.dtype(lay.endian + dtype)  # noqa: B023
                return np.ndarray((n_rows, cols), dt, block, off, (W, dt.itemsize))  # noqa: B023

            if lay.stamp_off >= 0:
                sec = strided(lay.stamp_off, "u4" if ros1 else "i4", 1)[:, 0].astype(np.int64)
                nsec = strided(lay.stamp_off + 4, "u4", 1)[:, 0].astype(np.int64)
                stamp[out] = sec * 1_000_000_000 + nsec
            for a, (off, cnt) in enumerate(lay.arrays):
                if cnt:
                    vals[li][a][out] = strided(off, "f8", cnt)
            # structure check: every structural byte equals the first row's, compared as
            # masked 64-bit words (varying bytes and the padding masked out)
            wmask, wcols = _word_mask(lay, L, W)
            words = block.view(np.uint64)
            same = np.ones(n_rows, bool)
            for col, m in zip(wcols.tolist(), wmask.tolist(), strict=True):  # a word at a time
                word = words[:, col]  # (a reduction over the row's words is several times slower)
                if m == 0xFFFF_FFFF_FFFF_FFFF:
                    same &= word == word[0]
                else:
                    same &= (word & np.uint64(m)) == (word[0] & np.uint64(m))
            if same.all():
                ok[out] = True
                lid[out] = li
                continue
            good, badr = rows[same] + base, rows[~same]
            ok[good] = True
            lid[good] = li
            stamp[badr + base] = 0
            for a in range(len(lay.arrays)):
                vals[li][a][badr + base] = np.nan
            for k in badr:
                slow(b, int(k), base + int(k))
        base += len(b)
    return Decoded(stamp, ok, lid, layouts, vals)


def _layout_key(lay: Layout) -> tuple[object, ...]:
    return (lay.frame_id, lay.names, tuple(k for _, k in lay.arrays))


def combine(parts: list[Decoded]) -> Decoded:
    """Concatenate the results of :func:`decode_batch` on consecutive batches (layouts that
    are the same in several parts are merged)."""
    if len(parts) == 1:
        return parts[0]
    n = sum(len(p.stamp_ns) for p in parts)
    first = parts[0].layouts[0] if parts[0].layouts else None
    if first is not None and all(
        len(p.layouts) == 1
        and _layout_key(p.layouts[0]) == _layout_key(first)
        and bool((p.layout_id == 0).all())
        for p in parts
    ):
        # the common case: one layout throughout, every row decoded: plain concatenation
        return Decoded(
            np.concatenate([p.stamp_ns for p in parts]),
            np.concatenate([p.ok for p in parts]),
            np.zeros(n, np.int64),
            [first],
            [[np.concatenate([p.values[0][a] for p in parts]) for a in range(len(first.arrays))]],
        )
    layouts: list[Layout] = []
    keys: dict[tuple[object, ...], int] = {}
    lid = np.full(n, -1, np.int64)
    vals: list[list[F64]] = []
    base = 0
    for p in parts:
        m = len(p.stamp_ns)
        for li, lay in enumerate(p.layouts):
            key = _layout_key(lay)
            if key not in keys:
                keys[key] = len(layouts)
                layouts.append(lay)
                vals.append([np.full((n, k), np.nan) for _, k in lay.arrays])
            g = keys[key]
            rows = p.layout_id == li
            lid[base : base + m][rows] = g
            for a in range(len(lay.arrays)):
                vals[g][a][base : base + m][rows] = p.values[li][a][rows]
        base += m
    return Decoded(
        np.concatenate([p.stamp_ns for p in parts]),
        np.concatenate([p.ok for p in parts]),
        lid,
        layouts,
        vals,
    )
