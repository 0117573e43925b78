"""Message payloads in bulk: one byte buffer and, per message, where its payload is.

Readers hand the decoders :class:`Batch` objects instead of one ``bytes`` per message, so
that messages of one layout can be gathered into a 2-D array and decoded with numpy at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Batch"]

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
        """The payloads of ``rows`` (all of size ``length``) as an array (len(rows), length).

        Rows are copied out of a zero-copy sliding-window view of the buffer, so the gather
        moves each payload once and builds no per-byte index.
        """
        if length == 0:
            return np.zeros((len(rows), 0), np.uint8)
        win = np.lib.stride_tricks.sliding_window_view(self.buf, length)
        out: U8 = win[self.start[rows]]
        return out

    @classmethod
    def concat(cls, batches: Sequence[Batch]) -> Batch:
        """One batch over the buffers of several (each buffer copied once, whole)."""
        if len(batches) == 1:
            return batches[0]
        if not batches:
            z = np.zeros(0, np.int64)
            return cls(np.zeros(0, np.uint8), z, z, z)
        bases = np.cumsum([0] + [len(b.buf) for b in batches[:-1]])
        return cls(
            np.concatenate([b.buf for b in batches]),
            np.concatenate([b.start + base for b, base in zip(batches, bases, strict=True)]),
            np.concatenate([b.size for b in batches]),
            np.concatenate([b.log_ns for b in batches]),
        )

    @classmethod
    def from_payloads(cls, payloads: Sequence[bytes], log_ns: Sequence[int]) -> Batch:
        """A batch over a list of ``bytes`` (readers of formats without a fast path)."""
        size = np.fromiter((len(p) for p in payloads), np.int64, len(payloads))
        start = np.zeros(len(payloads), np.int64)
        if len(payloads) > 1:
            start[1:] = np.cumsum(size)[:-1]
        # 8 spare bytes after the last payload: the decoders read whole words
        buf = np.frombuffer(b"".join(payloads) + bytes(8), np.uint8)
        return cls(buf, start, size, np.asarray(log_ns, np.int64))
