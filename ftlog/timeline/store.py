"""The frame table's columns as the analysis' stages read them, by row range a block at a
time: held whole in memory (:class:`MemoryStore`, one block: a session that fits) or on
disk (:class:`Store`, a long session's blocks: plain files read with ``np.fromfile``, no
mapping, so what was read is not held). Every stage after the frame table is written once
over this interface (:class:`FrameStore`); which store a session gets is the analysis' choice,
not the stages'.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FrameStore",
    "MemoryStore",
    "Store",
    "StoreColumn",
    "column",
]


class FrameStore(Protocol):
    """Columns of equal length (``t_ns`` among them) read by row range, a block at a time."""

    #: True: the columns are held in memory, one block (reads are views)
    whole: bool

    @property
    def n(self) -> int: ...

    def put(self, name: str, arr: NDArray[Any], first: bool = False) -> None: ...

    def read(self, name: str, a: int, b: int) -> NDArray[Any]: ...

    def rows_at(
        self, t_ns: NDArray[np.int64] | list[int], side: Literal["left", "right"] = "left"
    ) -> NDArray[np.intp]: ...

    def blocks(self) -> list[tuple[int, int]]: ...

    def close(self) -> None: ...


@dataclass
class _File:
    """One column on disk: its file, row width and type."""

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
    columns: dict[str, _File] = field(default_factory=dict)
    bounds: list[int] = field(default_factory=lambda: [0])
    last_ns: list[int] = field(default_factory=list)

    whole = False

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
                c = self.columns[name] = _File(self.folder / f"{name}.bin", width, a.dtype)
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
            c = self.columns[name] = _File(self.folder / f"{name}.bin", width, a.dtype)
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


class MemoryStore:
    """The frame table held whole: one block, its columns the arrays themselves (reads are
    views; :meth:`put` replaces a derived column)."""

    whole = True

    def __init__(self, t_ns: NDArray[np.int64], cols: dict[str, NDArray[Any]]) -> None:
        self.columns: dict[str, NDArray[Any]] = {"t_ns": t_ns, **cols}

    @property
    def n(self) -> int:
        return len(self.columns["t_ns"])

    def put(self, name: str, arr: NDArray[Any], first: bool = False) -> None:
        if first or name not in self.columns:
            self.columns[name] = arr
        else:
            self.columns[name] = np.concatenate((self.columns[name], arr))

    def read(self, name: str, a: int, b: int) -> NDArray[Any]:
        return self.columns[name][max(0, a) : b]

    def rows_at(
        self, t_ns: NDArray[np.int64] | list[int], side: Literal["left", "right"] = "left"
    ) -> NDArray[np.intp]:
        t = np.asarray(t_ns, np.int64).ravel()
        return np.searchsorted(self.columns["t_ns"], t, side=side).astype(np.intp)

    def blocks(self) -> list[tuple[int, int]]:
        return [(0, self.n)]

    def close(self) -> None:
        self.columns.clear()


class StoreColumn:
    """A column of a store as far as indexing goes: ``c[i]``, ``c[a:b]``, ``c[idx]``,
    ``len(c)`` and ``c.searchsorted(x)``, each read by row range (from disk, for a
    :class:`Store`)."""

    def __init__(self, store: FrameStore, read: Callable[[int, int], NDArray[Any]]) -> None:
        self.store, self._read = store, read

    def __len__(self) -> int:
        return self.store.n

    def __getitem__(self, key: Any) -> Any:
        n = self.store.n
        if isinstance(key, slice):
            a, b, step = key.indices(n)
            return self._read(a, b)[::step]
        if isinstance(key, (int, np.integer)):
            k = int(key) + (n if int(key) < 0 else 0)
            return self._read(k, k + 1)[0]
        idx = np.asarray(key, np.intp)
        idx = np.where(idx < 0, idx + n, idx)
        if idx.size == 0:
            return self._read(0, 0)
        out = None
        for a, b in self.store.blocks():
            sel = np.flatnonzero((idx >= a) & (idx < b))
            if not sel.size:
                continue
            lo, hi = int(idx[sel].min()), int(idx[sel].max()) + 1
            part = self._read(lo, hi)[idx[sel] - lo]
            if out is None:
                out = np.empty((idx.size, *part.shape[1:]), part.dtype)
            out[sel] = part
        return out

    def searchsorted(self, x: Any, side: Literal["left", "right"] = "left") -> NDArray[np.intp]:
        return self.store.rows_at(np.atleast_1d(np.asarray(x, np.int64)), side)


def column(store: FrameStore, name: str) -> Any:
    """The store's column ``name`` read on demand: the array itself when held whole, else a
    :class:`StoreColumn`."""
    if store.whole:
        return store.read(name, 0, store.n)
    return StoreColumn(store, lambda a, b: store.read(name, a, b))
