"""This process's own peak resident set (for the scripts run in their own interpreter)."""

from __future__ import annotations

import resource


def peak_rss() -> int:
    """Bytes: ``VmHWM`` of ``/proc/self/status``, the high-water mark of this program's own
    address space. ``getrusage``'s ``ru_maxrss`` is not that on Linux: it survives exec, so a
    script started from a large process (pytest after a few analyses) reports its parent's
    memory. Elsewhere, ``ru_maxrss``."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
