"""Message payloads in bulk: one byte buffer and, per message, where its payload is.

Readers hand the decoders :class:`Batch` objects instead of one ``bytes`` per message, so
that messages of one layout can be gathered into a 2-D array and decoded with numpy at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]
I64 = NDArray[np.int64]


@dataclass
class Batch:
    """Payloads ``buf[start[k] : start[k] + size[k]]`` with log times ``log_ns[k]``."""

    buf: U8
    start: I64
    size: I64
    log_ns: I64

    def __len__(self) -> int:
        return len(self.start)

    def payload(self, k: int) -> bytes:
        s = int(self.start[k])
        return bytes(self.buf[s : s + int(self.size[k])])

    def block(self, rows: I64, length: int) -> U8:
        """The payloads of ``rows`` (all of size ``length``) as an array (len(rows), length)."""
        idx = self.start[rows][:, None] + np.arange(length, dtype=np.int64)[None, :]
        out: U8 = self.buf[idx]
        return out

    @classmethod
    def from_payloads(cls, payloads: Sequence[bytes], log_ns: Sequence[int]) -> Batch:
        """A batch over a list of ``bytes`` (readers of formats without a fast path)."""
        size = np.fromiter((len(p) for p in payloads), np.int64, len(payloads))
        start = np.zeros(len(payloads), np.int64)
        if len(payloads) > 1:
            start[1:] = np.cumsum(size)[:-1]
        buf = np.frombuffer(b"".join(payloads), np.uint8) if payloads else np.zeros(0, np.uint8)
        return cls(buf, start, size, np.asarray(log_ns, np.int64))


def gather_u64(buf: U8, pos: I64) -> I64:
    """Little-endian uint64 at byte positions ``pos`` (any alignment), as int64."""
    idx = pos[:, None] + np.arange(8, dtype=np.int64)[None, :]
    out: I64 = buf[idx].copy().view("<u8")[:, 0].astype(np.int64)
    return out


def gather_u32(buf: U8, pos: I64) -> I64:
    """Little-endian uint32 at byte positions ``pos``, as int64."""
    idx = pos[:, None] + np.arange(4, dtype=np.int64)[None, :]
    out: I64 = buf[idx].copy().view("<u4")[:, 0].astype(np.int64)
    return out


def gather_u16(buf: U8, pos: I64) -> I64:
    """Little-endian uint16 at byte positions ``pos``, as int64."""
    idx = pos[:, None] + np.arange(2, dtype=np.int64)[None, :]
    out: I64 = buf[idx].copy().view("<u2")[:, 0].astype(np.int64)
    return out
