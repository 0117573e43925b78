"""Fleet analysis: ``ftlog batch --jobs 2`` against ``--jobs 1`` on the same sessions.

Makes ``--sessions`` one-minute sessions (benchmarks/session_gen.py), runs the batch with one
and with two worker processes into fresh folders, with every output and without the rerun
recording, and prints the times and the ratios (target on a 2-core machine: ≥ 1.7×).
Run: ``python benchmarks/batch.py [--sessions 20]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from session_gen import write_session

from ftlog.fleet import run_batch

OPTIONS = {"rrd": True, "detection": {}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=20)
    ap.add_argument("--minutes", type=float, default=1.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "in").mkdir()
        print(f"writing {args.sessions} sessions of {args.minutes:g} min …", file=sys.stderr)
        for k in range(args.sessions):
            write_session(d / "in" / f"s{k:02d}.mcap", args.minutes, seed=k)
        for rrd in (True, False):
            times = {}
            for jobs in (1, 2):
                t = time.perf_counter()
                res = run_batch(
                    [d / "in"], d / f"out{jobs}{rrd}", {**OPTIONS, "rrd": rrd}, jobs=jobs
                )
                times[jobs] = time.perf_counter() - t
                assert len(res.ran) == args.sessions and not res.failed
            what = "every output (rrd included)" if rrd else "every output but the rrd (--no-rrd)"
            print(f"{args.sessions} sessions of {args.minutes:g} min, {what}")
            print(f"ftlog batch --jobs 1   {times[1]:7.2f} s")
            print(
                f"ftlog batch --jobs 2   {times[2]:7.2f} s   speed-up {times[1] / times[2]:.2f}× "
                "(target ≥ 1.7×)"
            )


if __name__ == "__main__":
    main()
