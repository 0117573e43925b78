"""Decoders for the two ROS 2 messages that dominate F/T recordings (CDR, either endianness).

``decode_wrench_batch`` decodes many ``geometry_msgs/msg/WrenchStamped`` at once with numpy
(messages grouped by length, so each group shares one layout); anything it cannot prove it
decodes exactly goes through the per-message decoder. Offsets count from after the 4-byte
encapsulation header, as CDR alignment does.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ReaderError


class CdrError(ReaderError):
    """A message's bytes do not decode as the type its channel declares."""


def _align(off: int, n: int) -> int:
    return (off + n - 1) // n * n


class _Cursor:
    """Sequential CDR reader over one message (offsets relative to the data after the header)."""

    __slots__ = ("buf", "end", "off", "pre")

    def __init__(self, data: bytes) -> None:
        if len(data) < 4:
            raise CdrError("message shorter than the CDR header")
        kind = data[1]
        if data[0] != 0 or kind not in (0, 1, 2, 3):
            raise CdrError(f"unknown CDR encapsulation {data[:2].hex()}")
        self.pre = "<" if kind & 1 else ">"
        self.buf = data
        self.off = 0
        self.end = len(data) - 4

    def _take(self, fmt: str, size: int, align: int) -> tuple[object, ...]:
        self.off = _align(self.off, align)
        if self.off + size > self.end:
            raise CdrError("message ends inside a field")
        vals = struct.unpack_from(self.pre + fmt, self.buf, 4 + self.off)
        self.off += size
        return vals

    def u32(self) -> int:
        return int(self._take("I", 4, 4)[0])  # type: ignore[call-overload,no-any-return]

    def i32(self) -> int:
        return int(self._take("i", 4, 4)[0])  # type: ignore[call-overload,no-any-return]

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.off + n > self.end:
            raise CdrError("bad string length")
        raw = self.buf[4 + self.off : 4 + self.off + n - 1]
        self.off += n
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise CdrError("string is not UTF-8") from None

    def f64s(self, n: int) -> NDArray[np.float64]:
        if n == 0:
            return np.empty(0)
        self.off = _align(self.off, 8)
        if self.off + 8 * n > self.end:
            raise CdrError("message ends inside a float64 sequence")
        dt = np.dtype(self.pre + "f8")
        out = np.frombuffer(self.buf, dt, n, 4 + self.off).astype(np.float64)
        self.off += 8 * n
        return out

    def seq_len(self, elem_size: int) -> int:
        n = self.u32()
        if n * elem_size > self.end - self.off:
            raise CdrError("sequence longer than the message")
        return n


def decode_stamp_frame(c: _Cursor) -> tuple[int, str]:
    sec = c.i32()
    nsec = c.u32()
    return sec * 1_000_000_000 + nsec, c.string()


def decode_wrench(data: bytes) -> tuple[int, str, NDArray[np.float64]]:
    """One WrenchStamped: (stamp ns, frame_id, [fx fy fz mx my mz])."""
    c = _Cursor(data)
    t, frame = decode_stamp_frame(c)
    return t, frame, c.f64s(6)


def decode_joint_state(
    data: bytes,
) -> tuple[int, tuple[str, ...], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """One JointState: (stamp ns, names, position, velocity, effort)."""
    c = _Cursor(data)
    t, _ = decode_stamp_frame(c)
    n = c.seq_len(5)
    names = tuple(c.string() for _ in range(n))
    pos = c.f64s(c.seq_len(8))
    vel = c.f64s(c.seq_len(8))
    eff = c.f64s(c.seq_len(8))
    return t, names, pos, vel, eff


def decode_string(data: bytes) -> str:
    """One std_msgs/msg/String."""
    return _Cursor(data).string()


def decode_wrench_batch(
    payloads: Sequence[bytes],
) -> tuple[NDArray[np.int64], NDArray[np.float64], list[str], NDArray[np.bool_]]:
    """Decode many WrenchStamped messages.

    Returns
    -------
    stamp_ns : ndarray, shape (N,), int64
    wrench : ndarray, shape (N, 6)
    frame_ids : list of str
        The distinct frame ids seen.
    ok : ndarray, shape (N,), bool
        False where a message did not decode (its row is NaN).
    """
    n = len(payloads)
    stamp = np.zeros(n, np.int64)
    wrench = np.full((n, 6), np.nan)
    ok = np.zeros(n, bool)
    frames: set[str] = set()
    lengths = np.fromiter((len(p) for p in payloads), np.int64, n)
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        first = payloads[idx[0]]
        fast = length >= 20 and first[:4] == b"\x00\x01\x00\x00"
        if fast:
            slen = int.from_bytes(first[12:16], "little")
            off = 4 + _align(12 + slen, 8)
            fast = slen >= 1 and off + 48 == length
        if fast:
            block = np.frombuffer(b"".join(payloads[int(i)] for i in idx), np.uint8).reshape(
                -1, length
            )
            same = (
                (block[:, :4] == block[0, :4]).all(1)
                & (block[:, 12:16].view("<u4")[:, 0] == slen)
                & (block[:, 16 : 16 + slen] == block[0, 16 : 16 + slen]).all(1)
            )
            sec = block[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
            nsec = block[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
            vals = block[:, off : off + 48].copy().view("<f8")
            good = idx[same]
            stamp[good] = (sec * 1_000_000_000 + nsec)[same]
            wrench[good] = vals[same]
            ok[good] = True
            try:
                frames.add(bytes(first[16 : 16 + slen - 1]).decode("utf-8"))
            except UnicodeDecodeError:
                ok[good] = False
            idx = idx[~same]
        for i in idx:  # slow path: anything the block decode could not prove
            try:
                t, fr, w = decode_wrench(payloads[int(i)])
            except CdrError:
                continue
            stamp[i], wrench[i], ok[i] = t, w, True
            frames.add(fr)
    return stamp, wrench, sorted(frames), ok
