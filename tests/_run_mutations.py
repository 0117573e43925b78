"""Mutated recordings (bytes flipped, cut, spliced) through the readers, in a process of its
own so its memory can be capped and measured: prints JSON {examples, failures, maxrss}."""

from __future__ import annotations

import contextlib
import json
import resource
import signal
import sys
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

if __name__ == "__main__":  # run as a script: the repository, for tests._peak
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ftlog.errors import FtlogError
from ftlog.io.info import session_info
from ftlog.io.session import read_session
from tests._peak import peak_rss


class AlarmError(Exception):
    pass


def _raise(*_a: object) -> None:
    raise AlarmError


def main(seed_file: str, examples: int) -> None:
    # a hard cap: a reader that tried to allocate GiBs would fail here, not swap
    cap = 3 * 1024**3
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    valid = Path(seed_file).read_bytes()
    tmp = Path(tempfile.mkdtemp())
    failures: list[str] = []
    count = [0]

    @settings(
        max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck)
    )
    @given(data=st.data())
    def run(data: st.DataObject) -> None:
        b = bytearray(valid)
        for _ in range(data.draw(st.integers(1, 3))):
            op = data.draw(st.sampled_from(["flip", "cut", "splice"]))
            at = data.draw(st.integers(0, max(0, len(b) - 1)))
            if op == "flip" and b:
                b[at] ^= data.draw(st.integers(1, 255))
            elif op == "cut":
                b = b[:at]
            else:
                n = data.draw(st.integers(1, 512))
                b[at:at] = b[max(0, at - n) : at]
        p = tmp / "m.mcap"
        p.write_bytes(bytes(b))
        count[0] += 1
        signal.signal(signal.SIGALRM, _raise)
        signal.alarm(20)
        try:
            for fn in (read_session, session_info):
                with contextlib.suppress(FtlogError):
                    fn(p)
        except BaseException as exc:
            failures.append(f"{type(exc).__name__}: {exc}")
        finally:
            signal.alarm(0)

    run()
    print(
        json.dumps(
            {
                "examples": count[0],
                "failures": failures[:10],
                "maxrss": peak_rss(),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
