"""A long session's frame columns on disk, written a block at a time and read back by row
range: plain files read with ``np.fromfile`` (no mapping, so what was read is not held).
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray


@dataclass
class Column:
    """One column: its file, row width and type."""

    path: Path
    width: int
    dtype: np.dtype[Any]
    rows: int = 0


@dataclass
class Store:
    """Columns of equal length, appended to a block at a time.

    Attributes
    ----------
    bounds : list of int
        Row where each appended block starts, and the total at the end.
    last_ns : list of int
        Each block's last stamp (for searches by time; an empty block repeats the one
        before, so that the list stays sorted).
    """

    folder: Path
    columns: dict[str, Column] = field(default_factory=dict)
    bounds: list[int] = field(default_factory=lambda: [0])
    last_ns: list[int] = field(default_factory=list)

    @classmethod
    def create(cls, under: Path | None = None) -> Store:
        return cls(Path(tempfile.mkdtemp(prefix="ftlog-blocks-", dir=under)))

    @property
    def n(self) -> int:
        return self.bounds[-1]

    def append(self, t_ns: NDArray[np.int64], cols: dict[str, NDArray[Any]]) -> None:
        """Append one block: ``t_ns`` (n,) and columns of n rows (n, width) or (n,)."""
        n = len(t_ns)
        for name, arr in {"t_ns": t_ns, **cols}.items():
            a = np.ascontiguousarray(arr)
            c = self.columns.get(name)
            if c is None:
                width = 1 if a.ndim == 1 else int(a.shape[1])
                c = self.columns[name] = Column(self.folder / f"{name}.bin", width, a.dtype)
            with open(c.path, "ab") as fh:
                a.tofile(fh)
            c.rows += n
        self.bounds.append(self.bounds[-1] + n)
        before = self.last_ns[-1] if self.last_ns else np.iinfo(np.int64).min
        self.last_ns.append(int(t_ns[-1]) if n else before)

    def put(self, name: str, arr: NDArray[Any], first: bool = False) -> None:
        """Append rows to a derived column written a block at a time, in order (``first``:
        start it afresh)."""
        a = np.ascontiguousarray(arr)
        c = self.columns.get(name)
        if c is None or first:
            width = 1 if a.ndim == 1 else int(a.shape[1])
            c = self.columns[name] = Column(self.folder / f"{name}.bin", width, a.dtype)
            c.path.unlink(missing_ok=True)
        with open(c.path, "ab") as fh:
            a.tofile(fh)
        c.rows += len(a)

    def read(self, name: str, a: int, b: int) -> NDArray[Any]:
        """Rows ``[a, b)`` of a column: shape (b - a,) or (b - a, width)."""
        c = self.columns[name]
        a, b = max(0, a), min(b, c.rows)
        if b <= a:
            return np.zeros((0,) if c.width == 1 else (0, c.width), c.dtype)
        out = np.fromfile(
            c.path, c.dtype, count=(b - a) * c.width, offset=a * c.width * c.dtype.itemsize
        )
        return out if c.width == 1 else out.reshape(b - a, c.width)

    def rows_at(
        self, t_ns: NDArray[np.int64] | list[int], side: Literal["left", "right"] = "left"
    ) -> NDArray[np.intp]:
        """``np.searchsorted`` of the whole ``t_ns`` column, a block at a time."""
        t = np.asarray(t_ns, np.int64).ravel()
        out = np.full(len(t), self.n, np.intp)
        last = np.asarray(self.last_ns, np.int64)
        k = np.searchsorted(last, t, side=side)  # the first block reaching each x
        for kb in np.unique(k[k < len(last)]):  # each block read once
            sel = k == kb
            a = self.bounds[kb]
            col = self.read("t_ns", a, self.bounds[kb + 1])
            out[sel] = a + np.searchsorted(col, t[sel], side=side)
        return out

    def blocks(self) -> list[tuple[int, int]]:
        """Each appended block's row range."""
        return [(a, b) for a, b in zip(self.bounds[:-1], self.bounds[1:], strict=True)]

    def close(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
