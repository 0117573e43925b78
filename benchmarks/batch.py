"""Fleet analysis: ``ftlog batch --jobs 2`` against ``--jobs 1`` on the same sessions.

Makes ``--sessions`` one-minute sessions (benchmarks/session_gen.py), then times the command a
user runs, ``ftlog batch IN --out OUT --jobs N`` (each run a fresh process into a fresh
folder, start-up and the fleet report included), with every output and with ``--no-rrd``.
``--repeat`` rounds alternate which of the two goes first; the medians and the ratio are
printed (target on a 2-core machine: ≥ 1.7×). The per-session seconds of the manifests show
how much of the difference is contention between the workers.
Run: ``python benchmarks/batch.py [--sessions 20] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from session_gen import write_session

from ftlog.fleet import MANIFEST, read_manifest


def ftlog_command() -> list[str]:
    """The installed console script beside this interpreter, else ``python -m``."""
    script = Path(sys.executable).parent / "ftlog"
    return [str(script)] if script.exists() else [sys.executable, "-m", "ftlog.cli.main"]


def run(inp: Path, out: Path, jobs: int, rrd: bool) -> tuple[float, float]:
    """Wall seconds of one ``ftlog batch`` and the mean per-session seconds it recorded."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [*ftlog_command(), "batch", str(inp), "--out", str(out), "--jobs", str(jobs), "-q"]
    if not rrd:
        cmd.append("--no-rrd")
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr}")
    wall = time.perf_counter() - t
    manifest = read_manifest(out / MANIFEST)
    secs = [e["summary"]["seconds"] for e in manifest.values()]
    assert all(e["summary"]["status"] == "ok" for e in manifest.values())
    return wall, statistics.mean(secs)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=20)
    ap.add_argument("--minutes", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        inp = d / "in"
        inp.mkdir()
        print(f"writing {args.sessions} sessions of {args.minutes:g} min …", file=sys.stderr)
        for k in range(args.sessions):
            write_session(inp / f"s{k:02d}.mcap", args.minutes, seed=k)
        for rrd in (True, False):
            walls: dict[int, list[float]] = {1: [], 2: []}
            per: dict[int, list[float]] = {1: [], 2: []}
            for r in range(args.repeat):
                for jobs in (1, 2) if r % 2 == 0 else (2, 1):
                    w, s = run(inp, d / f"out{jobs}", jobs, rrd)
                    walls[jobs].append(w)
                    per[jobs].append(s)
            what = "every output (rrd included)" if rrd else "every output but the rrd (--no-rrd)"
            print(f"{args.sessions} sessions of {args.minutes:g} min, {what}, {args.repeat} runs")
            med = {j: statistics.median(walls[j]) for j in walls}
            for j in (1, 2):
                print(
                    f"ftlog batch --jobs {j}   median {med[j]:6.2f} s "
                    f"(runs {', '.join(f'{x:.2f}' for x in walls[j])}); "
                    f"{statistics.median(per[j]):.3f} s per session"
                )
            ratios = ", ".join(f"{a / b:.2f}" for a, b in zip(walls[1], walls[2], strict=True))
            print(f"speed-up {med[1] / med[2]:.2f}× (per round {ratios}; target ≥ 1.7×)")


if __name__ == "__main__":
    main()
