"""Run ftlog info and analyze over every path given, in one process; print JSON results."""

from __future__ import annotations

import contextlib
import io
import json
import signal
import sys
import tempfile
import time
from pathlib import Path

if __name__ == "__main__":  # run as a script: the repository, for tests._peak
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ftlog.cli.main import main
from tests._peak import peak_rss


class AlarmError(Exception):
    pass


def _alarm(signum, frame):  # type: ignore[no-untyped-def]
    raise AlarmError


def run(args: list[str]) -> dict[str, object]:
    err = io.StringIO()
    t = time.perf_counter()
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(30)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc: object = main(args)
    except AlarmError:
        rc = "timeout"
    except SystemExit as exc:
        rc = exc.code
    except BaseException as exc:
        rc = f"exception {type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
    return {
        "args": args,
        "rc": rc,
        "seconds": time.perf_counter() - t,
        "stderr": err.getvalue().splitlines(),
    }


if __name__ == "__main__":
    urdf, *paths = sys.argv[1:]
    results = []
    with tempfile.TemporaryDirectory() as out:
        for p in paths:
            results.append(run(["info", p]))
            results.append(run(["analyze", p, "--urdf", urdf, "--out", out, "-q", "--no-rrd"]))
    maxrss = peak_rss()
    print(json.dumps({"results": results, "maxrss": maxrss}))
