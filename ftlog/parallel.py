"""How many threads ftlog's own block loops may use, and helpers to run them.

numpy lets go of the interpreter inside every operation on more than a few hundred numbers,
so blocks of frames processed on several threads overlap. The count is ``FTLOG_THREADS`` when
set (``ftlog batch`` sets it to the cores per worker process), else the machine's core count.
Work made of many small numpy operations (a contact's localization: thousands of them on
arrays of a few thousand numbers) holds the interpreter most of the time; it goes to
processes forked from this one (:func:`map_forked`).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Any, TypeVar

__all__ = ["block_size", "even_parts", "map_forked", "pipelined", "run_blocks", "threads"]

T = TypeVar("T")
R = TypeVar("R")
S = TypeVar("S")


def threads() -> int:
    """Threads for block loops (at least 1)."""
    env = os.environ.get("FTLOG_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    return max(1, os.cpu_count() or 1)


def block_size(one: int, many: int) -> int:
    """Rows per block: ``one`` on a single thread (small enough for the core's own cache: a
    batch runs one such process per core, and they share the last-level cache), ``many`` on
    several (big enough that numpy's work, done without the interpreter lock, dominates)."""
    return one if threads() < 2 else many


class _Pool:
    """The threads :func:`run_blocks` hands its blocks to, started once (a thread's start
    costs about a millisecond here: twenty calls of a compensation paid 24 ms for them) and
    started again in a forked child (whose copy has no threads) or for another count."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.pool: ThreadPoolExecutor | None = None
        self.size = 0
        self.here = threading.local()  # ``worker`` set on the pool's own threads

    def get(self, n: int) -> ThreadPoolExecutor:
        with self.lock:
            if self.pool is None or self.size != n:
                if self.pool is not None:
                    self.pool.shutdown(wait=False)
                self.pool = ThreadPoolExecutor(n, "ftlog-block", initializer=self._mark)
                self.size = n
            return self.pool

    def _mark(self) -> None:
        self.here.worker = True

    def on_worker(self) -> bool:
        """Whether this thread is one of the pool's (its blocks then run on it, in order:
        waiting on the pool from inside it could wait for ever)."""
        return bool(getattr(self.here, "worker", False))

    def forget(self) -> None:
        """In a forked child: the parent's threads are not there."""
        self.lock = threading.Lock()
        self.pool, self.size = None, 0


_BLOCKS = _Pool()
os.register_at_fork(after_in_child=_BLOCKS.forget)


def run_blocks(fn: Callable[[int], None], starts: Iterable[int]) -> None:
    """Call ``fn(start)`` for every block start, on :func:`threads` threads (in order on one,
    and inside another call's block).

    ``fn`` must write disjoint parts of its outputs; the first exception is re-raised (after
    every block has ended)."""
    todo = list(starts)
    n = min(threads(), len(todo))
    if n <= 1 or _BLOCKS.on_worker():
        for s in todo:
            fn(s)
        return
    futs = [_BLOCKS.get(threads()).submit(fn, s) for s in todo]
    wait(futs)
    for fut in futs:
        fut.result()


def pipelined(
    produce: Callable[[T], R], consume: Callable[[T, R], S], items: Sequence[T]
) -> list[S]:
    """``[consume(x, produce(x)) for x in items]``, each ``produce`` on a pool thread while
    this one consumes the item before it: work done mostly outside the interpreter lock (large
    numpy operations) beside work that holds it. In order on this thread alone on one
    thread, inside a pool's block, or for fewer than two items; the first exception is
    re-raised (after the item being produced has ended)."""
    if len(items) < 2 or threads() < 2 or _BLOCKS.on_worker():
        return [consume(x, produce(x)) for x in items]
    pool = _BLOCKS.get(threads())
    out: list[S] = []
    ahead = pool.submit(produce, items[0])
    try:
        for k, x in enumerate(items):
            got = ahead.result()
            if k + 1 < len(items):
                ahead = pool.submit(produce, items[k + 1])
            out.append(consume(x, got))
    finally:
        ahead.exception()  # never left running behind an exception
    return out


#: the function :func:`map_forked`'s processes run (inherited through the fork: never pickled)
_TASK: Callable[[Any], Any] | None = None


def _run_task(arg: Any) -> Any:
    assert _TASK is not None
    return _TASK(arg)


def map_forked(fn: Callable[[T], R], args: Sequence[T]) -> list[R]:
    """``[fn(a) for a in args]``, each on one of :func:`threads` processes forked from this one
    (they inherit ``fn`` and everything it reads: only the arguments and the results are
    pickled), in order. In this process alone on one thread, where processes cannot be
    forked, or for fewer than two arguments; the first exception is re-raised."""
    global _TASK
    n = min(threads(), len(args))
    if n < 2 or "fork" not in multiprocessing.get_all_start_methods() or _TASK is not None:
        return [fn(a) for a in args]
    _TASK = fn
    try:
        with multiprocessing.get_context("fork").Pool(n) as pool:
            return pool.map(_run_task, args, chunksize=1)
    finally:
        _TASK = None


def even_parts(weights: Sequence[int], parts: int) -> list[list[int]]:
    """Indices ``0 … len(weights) - 1`` in at most ``parts`` contiguous runs of about equal
    total weight (none empty)."""
    if not weights:
        return []
    total = float(sum(weights)) or 1.0
    out: list[list[int]] = [[]]
    acc = 0.0
    for i, w in enumerate(weights):
        if out[-1] and acc >= total * len(out) / parts and len(out) < parts:
            out.append([])
        out[-1].append(i)
        acc += w
    return out
