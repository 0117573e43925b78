"""Reading a session from object storage against reading it from disk, side by side.

Makes (or takes) a zstd ROS 2 MCAP of ``--minutes`` at 1 kHz (benchmarks/session_gen.py),
starts moto's S3 server on 127.0.0.1 in a process of its own, uploads the session, and reads
it with ``ftlog.io.session.read_session`` from the local file and from ``s3://``: each read in
a fresh process (so that each one's peak RSS is its own, the server's not counted), best of
``--repeat``. Prints, per source, the time, the bytes read against the file's size, the
requests and the peak RSS (and the RSS before reading: the imports and, for S3, the store's
client, ~28 MiB of s3fs/aiobotocore), then the ratios. With ``--extra-mib N`` the session
carries N MiB more of a topic ftlog does not use, recorded before the robot's data (chunks
of its own: what the index lets the remote read skip). With ``--blocks``, each process
analyzes the session in blocks instead (``ftlog.engine.run.analyze_blocks``, the block
length from the default ``--memory-limit``, as ``ftlog analyze`` on a session too long to
hold whole): the S3 row is the streaming source's ranged reads, the disk row its walk of the
file.

moto's server copies the whole stored object for every GET, ranged or not (its
``FakeKey.value``), so the time of the S3 row grows with requests × object size: it is
moto's cost, not a store's (the ``requests`` column says how many there were).

Run: ``python benchmarks/storage.py [--minutes 10] [--session FILE] [--extra-mib 0]
[--blocks]``
(needs the test extra: moto[server], s3fs).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
BUCKET = "ftlog-bench"
ENV = {
    "AWS_ACCESS_KEY_ID": "bench",
    "AWS_SECRET_ACCESS_KEY": "bench-secret",
    "AWS_DEFAULT_REGION": "us-east-1",
}


def _rss_now() -> int:
    """This process's resident memory now, bytes (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def child(source: str, blocks: bool = False) -> None:
    """Read ``source`` once (``blocks``: analyze it in blocks) and print time, bytes read and
    peak RSS as one JSON line."""
    from ftlog.heap import session_bytes, tune_heap

    tune_heap(session_bytes([source]))  # as `ftlog analyze` does
    from ftlog.io import remote
    from ftlog.io.session import read_session
    from ftlog.storage.url import filesystem, is_url

    if is_url(source):
        filesystem(source)  # the store's client imported and made: in the baseline
    base = _rss_now()
    t = time.perf_counter()
    if blocks:
        from ftlog.engine.run import EngineSettings, analyze_blocks
        from ftlog.export.session import default_memory_limit

        engine = EngineSettings(memory_limit=default_memory_limit())
        a, store = analyze_blocks(source, None, engine)
        store.store.close()
        n = a.timeline.n_frames
    else:
        n = len(read_session(source).wrench.t_ns)
    seconds = time.perf_counter() - t
    got = remote.reads()
    nbytes = got[0][1] if got else os.stat(source).st_size  # a local file is walked whole
    requests = got[0][3] if got else 0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out = {"s": seconds, "bytes": nbytes, "rss": peak, "base": base, "n": n, "req": requests}
    print(json.dumps(out))


def _run(source: str, env: dict[str, str], blocks: bool) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, __file__, "--child", source, *(["--blocks"] if blocks else [])],
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    if out.returncode:
        raise SystemExit(f"{source}: the reading process failed:\n{out.stderr[-3000:]}")
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _with_extra(src: Path, dst: Path, mib: int) -> Path:
    """``src`` rewritten by mcap's writer with ``mib`` MiB of an unused topic first."""
    import base64

    import numpy as np

    sys.path.insert(0, str(HERE.parent))
    from tests import formats

    msgs = formats.load(src)
    t0 = min(m[2] for m in msgs)
    blob = formats.TS2.types["std_msgs/msg/String"]
    rng = np.random.default_rng(0)
    dump = []
    for k in range(mib):
        text = base64.b64encode(rng.bytes(3 << 18)).decode()
        payload = bytes(formats.TS2.serialize_cdr(blob(text), "std_msgs/msg/String"))
        dump.append(("/camera/dump", "std_msgs/msg/String", t0 - 10**9 + k, payload))
    return formats.write_mcap(dump + msgs, dst, chunk_size=1 << 20)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--session", type=Path, help="an MCAP to read (default: one made)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--extra-mib", type=int, default=0)
    ap.add_argument("--blocks", action="store_true", help="analyze in blocks, not read whole")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.child, a.blocks)
        return
    import boto3

    with tempfile.TemporaryDirectory(prefix="ftlog-bench-") as tmp:
        session = a.session
        if session is None:
            sys.path.insert(0, str(HERE))
            from session_gen import write_session

            session = write_session(Path(tmp) / "session.mcap", a.minutes)
        if a.extra_mib:
            session = _with_extra(session, Path(tmp) / "extra.mcap", a.extra_mib)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        endpoint = f"http://127.0.0.1:{port}"
        server = subprocess.Popen(
            [
                str(Path(sys.executable).with_name("moto_server")),
                "-H",
                "127.0.0.1",
                "-p",
                str(port),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            for _ in range(200):  # bounded: 10 s
                try:
                    socket.create_connection(("127.0.0.1", port), timeout=0.1).close()
                    break
                except OSError:
                    time.sleep(0.05)
            env = {**os.environ, **ENV, "AWS_ENDPOINT_URL": endpoint}
            client = boto3.client(
                "s3",
                endpoint_url=endpoint,
                aws_access_key_id=ENV["AWS_ACCESS_KEY_ID"],
                aws_secret_access_key=ENV["AWS_SECRET_ACCESS_KEY"],
                region_name="us-east-1",
            )
            client.create_bucket(Bucket=BUCKET)
            client.upload_file(str(session), BUCKET, "fleet/session.mcap")
            url = f"s3://{BUCKET}/fleet/session.mcap"
            size = session.stat().st_size
            rows = {}
            for name, source in (("disk", str(session)), ("s3 (moto, 127.0.0.1)", url)):
                runs = [_run(source, env, a.blocks) for _ in range(a.repeat)]
                rows[name] = min(runs, key=lambda r: r["s"])
                rows[name]["rss"] = max(r["rss"] for r in runs)
                rows[name]["base"] = max(r["base"] for r in runs)
        finally:
            server.terminate()
            server.wait(timeout=20)
    what = "frames" if a.blocks else "wrench samples"
    print(
        f"session: {size / 2**20:.1f} MiB, {rows['disk']['n']:.0f} {what} "
        f"({a.minutes:g} min{f', + {a.extra_mib} MiB unused topic' if a.extra_mib else ''}); "
        f"best of {a.repeat}, each {'analyzed in blocks' if a.blocks else 'read'} in a fresh "
        "process"
    )
    head = ("source", "time (s)", "bytes read (MiB)", "of size", "requests", "peak RSS (MiB)")
    print(
        f"{head[0]:<22}{head[1]:>10}{head[2]:>19}{head[3]:>9}{head[4]:>10}{head[5]:>16}"
        "  (before reading: imports, the store's client)"
    )
    for name, r in rows.items():
        print(
            f"{name:<22}{r['s']:>10.2f}{r['bytes'] / 2**20:>19.1f}"
            f"{100 * r['bytes'] / size:>8.1f}%{r['req'] or '-':>10}{r['rss'] / 2**20:>16.0f}"
            f"  ({r['base'] / 2**20:.0f})"
        )
    d, s3 = rows["disk"], rows["s3 (moto, 127.0.0.1)"]
    grow = (s3["rss"] - s3["base"]) / (d["rss"] - d["base"])
    print(
        f"ratio s3/disk: time {s3['s'] / d['s']:.2f}×, peak RSS {s3['rss'] / d['rss']:.2f}×, "
        f"peak RSS beyond the baseline (the read's own) {grow:.2f}×"
    )


if __name__ == "__main__":
    main()
