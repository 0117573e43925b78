"""Where the time of ``ftlog analyze`` goes: each stage's start and end, per thread.

Wraps the analysis' stage functions (reading, the frame table, the dynamics, the
compensation and its checks, the writers, the localization) and runs ``analyze_to`` on a
session twice (the first warms the caches), then prints one line per stage call of the
second run: its name, its thread, and its start, end and duration in seconds from the
run's start. What runs at once, and what waits on one core, shows in the columns.

Run: ``python benchmarks/timeline.py SESSION [--out DIR]`` (``FTLOG_THREADS`` as usual).
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import ftlog.engine.checks as checks
import ftlog.engine.choices as choices
import ftlog.engine.localize as localize
import ftlog.engine.stages as stages
import ftlog.export.rrd as rrd
import ftlog.export.session as session

STAGES: dict[Any, tuple[str, ...]] = {
    stages: ("read_session",),
    choices: (
        "session_model",
        "build_frames",
        "sensor_wrench",
        "fit_convention",
        "fit_mount",
        "coarse_offset",
        "compensate",
        "estimate_offset",
        "model_excess",
        "unit_checks",
    ),
    checks: ("better_links",),
    localize: ("localize_many", "localize_checked"),
    session: ("write_columns_parquet", "_write_rest"),
    rrd: ("_log_series", "_log_robot"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", type=Path)
    ap.add_argument("--out", type=Path, help="outputs here (default: a temporary folder)")
    args = ap.parse_args()
    start = [0.0]
    calls: list[tuple[str, str, float, float]] = []

    def wrap(fn: Callable[..., Any], name: str) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*a: Any, **k: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                calls.append(
                    (
                        name,
                        threading.current_thread().name,
                        t - start[0],
                        time.perf_counter() - start[0],
                    )
                )

        return timed

    for mod, names in STAGES.items():
        for name in names:
            setattr(mod, name, wrap(getattr(mod, name), name))
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        session.analyze_to(args.session, out)  # warm
        calls.clear()
        start[0] = time.perf_counter()
        session.analyze_to(args.session, out)
        total = time.perf_counter() - start[0]
    print(f"{'stage':24s} {'thread':24s} {'start':>7s} {'end':>7s} {'s':>7s}")
    for name, thread, a, b in sorted(calls, key=lambda c: c[2]):
        print(f"{name:24s} {thread[:24]:24s} {a:7.3f} {b:7.3f} {b - a:7.3f}")
    print(f"{'analyze_to':24s} {'':24s} {0.0:7.3f} {total:7.3f} {total:7.3f}")


if __name__ == "__main__":
    main()
