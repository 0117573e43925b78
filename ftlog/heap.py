"""The glibc heap policy for the session about to be analyzed: fast for ordinary sessions,
bounded for long ones.

The analysis allocates and frees whole-session arrays (a 1-minute session's (N, 6) wrench is
3 MB, a 60-minute one's 170 MB) and block temporaries. glibc's default policy maps and unmaps
each new large array afresh (a page fault per 4 KiB page) until its threshold has adapted,
and trims the heap top after every free. Measured with ``ftlog analyze`` on
``benchmarks/session_gen.py`` sessions (2 threads):

========================  ==================  ==================
policy                    10 min (79 MB)      60 min (477 MB)
========================  ==================  ==================
``bounded`` (1 MiB maps)  3.3 s, 0.58 GiB     13.2 s, 1.95 GiB
``fast`` (32 MiB maps)    2.7 s, 0.68 GiB     10.9 s, 2.13 GiB
========================  ==================  ==================

``fast`` keeps arrays of up to 32 MiB on a heap that is neither trimmed nor grown in small
steps; ``bounded`` maps every array over 1 MiB so that freeing it returns it at once (peak
RSS within the readers' 2 GiB for an hour of 1 kHz data). Sessions from
:data:`BOUNDED_FROM_BYTES` on get ``bounded``.

Both keep one arena (:data:`ARENA_MAX`): glibc gives each thread that allocates while
another does an arena of its own, and what one thread frees there the others do not reuse,
so that the block threads, the writers' and the reader's each held freed arrays of their
own. Measured with ``ftlog analyze`` (2 cores, default arenas → one): 10 minutes 3.1–3.6 →
3.1–3.3 s, 0.80–0.82 → 0.67–0.69 GiB; 60 minutes (in blocks) 25.2–26.7 → 21.2–23.9 s,
0.59–0.61 → 0.56–0.57 GiB; 8 hours 171 → 175 s, 0.86 → 0.70 GiB (numpy's allocations are
few and large; the interpreter's small objects, pyarrow's and rerun's buffers do not go
through them).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "ARENA_MAX",
    "BOUNDED_FROM_BYTES",
    "M_ARENA_MAX",
    "M_MMAP_THRESHOLD",
    "M_TOP_PAD",
    "M_TRIM_THRESHOLD",
    "POLICIES",
    "policy_for",
    "session_bytes",
    "tune_heap",
]

BOUNDED_FROM_BYTES = 256 << 20
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD, M_ARENA_MAX = -1, -2, -3, -8
#: glibc arenas under either policy (see the module's text)
ARENA_MAX = 1
POLICIES = {
    # name: (mmap threshold, trim threshold, top pad)
    "fast": (32 << 20, 64 << 20, 16 << 20),
    "bounded": (1 << 20, 128 << 10, 128 << 10),
}


def _libc() -> ctypes.CDLL | None:
    if sys.platform != "linux":
        return None
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:
        return None


def session_bytes(paths: Iterable[str | Path]) -> int:
    """The largest size of the sessions named (a ROS 2 bag folder: the sum of its files; a
    URL: the store's size of its object or prefix, nothing read); 0 for what does not
    exist."""
    from ftlog.errors import FtlogError
    from ftlog.storage.remote import bytes_of

    sizes = [0]
    for x in paths:
        with contextlib.suppress(OSError, FtlogError):  # (the command says what is wrong)
            sizes.append(bytes_of(x))
    return max(sizes)


def policy_for(nbytes: int) -> str:
    """``bounded`` for a session of ``nbytes`` from :data:`BOUNDED_FROM_BYTES` on, else
    ``fast``."""
    return "bounded" if nbytes >= BOUNDED_FROM_BYTES else "fast"


def tune_heap(nbytes: int) -> str:
    """Set the heap policy for a session of ``nbytes`` bytes in this process; returns its
    name (``system`` where glibc's ``mallopt`` is not available). Switching to ``bounded``
    also returns the free heap to the system. Threads that allocated before keep the arenas
    they have: call it before the analysis starts its threads."""
    libc = _libc()
    if libc is None or os.environ.get("FTLOG_HEAP") == "system":
        return "system"
    name = policy_for(nbytes)
    try:
        mmap_threshold, trim_threshold, top_pad = POLICIES[name]
        libc.mallopt(M_MMAP_THRESHOLD, mmap_threshold)
        libc.mallopt(M_TRIM_THRESHOLD, trim_threshold)
        libc.mallopt(M_TOP_PAD, top_pad)
        libc.mallopt(M_ARENA_MAX, ARENA_MAX)
        if name == "bounded":
            libc.malloc_trim(0)
    except AttributeError:
        return "system"
    return name
