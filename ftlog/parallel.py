"""How many threads ftlog's own block loops may use, and a helper to run them.

numpy lets go of the interpreter inside every operation on more than a few hundred numbers,
so blocks of frames processed on several threads overlap. The count is ``FTLOG_THREADS`` when
set (``ftlog batch`` sets it to the cores per worker process), else the machine's core count.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor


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


def run_blocks(fn: Callable[[int], None], starts: Iterable[int]) -> None:
    """Call ``fn(start)`` for every block start, on :func:`threads` threads (in order on one).

    ``fn`` must write disjoint parts of its outputs; the first exception is re-raised."""
    todo = list(starts)
    n = min(threads(), len(todo))
    if n <= 1:
        for s in todo:
            fn(s)
        return
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="ftlog-block") as pool:
        for fut in [pool.submit(fn, s) for s in todo]:
            fut.result()
