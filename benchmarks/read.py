"""Reading speed: ftlog against mcap_ros2 and rosbags on the same session, in one process.

Makes (or takes) a zstd ROS 2 MCAP of ``--minutes`` at 1 kHz (WrenchStamped 1 kHz,
JointState 500 Hz, 6 joints) and prints, in one run:

- ftlog's read into arrays (stamps, wrench, joint positions and velocities), and into the
  aligned frame table;
- ``mcap_ros2``'s ``iter_decoded_messages`` into the same arrays;
- rosbags' ``AnyReader`` + ``deserialize_cdr`` into the same arrays;
- the floor: zstd-decompressing every chunk of the file and nothing else;
- end to end: ``ftlog analyze`` (frames, dynamics, detection, localization, every output)
  against the per-message pipeline a user would write (mcap_ros2 decoding, interpolation,
  a Pinocchio RNEA per frame, compensation, a threshold);

with the ratios, and ftlog's peak RSS (measured before the peers run). The process runs
under the heap policy and BLAS threads that ``ftlog analyze`` sets (:mod:`ftlog.heap`).

Run: ``python benchmarks/read.py [--minutes 10] [--session FILE]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import struct
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `ftlog analyze` does
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from session_gen import write_session

from ftlog.dynamics.model import G0
from ftlog.export.session import analyze_to
from ftlog.heap import tune_heap
from ftlog.io.session import read_session
from ftlog.sim.scenarios import UR5_JOINTS, bundled_urdf
from ftlog.timeline.frames import build_frames


def timed(fn, repeat: int = 1):  # type: ignore[no-untyped-def]
    """Best time of ``repeat`` runs (the fast ones are repeated: warm caches for all)."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def ftlog_arrays(path: Path):  # type: ignore[no-untyped-def]
    rec = read_session(path)
    q, dq, _ = rec.joints.matrices(UR5_JOINTS)
    return rec, (rec.wrench.t_ns, rec.wrench.wrench, rec.joints.t_ns, q, dq)


class _Arrays:
    """What a user's loop collects from decoded messages (either library's objects)."""

    def __init__(self) -> None:
        self.tw: list[int] = []
        self.w: list[tuple[float, ...]] = []
        self.tj: list[int] = []
        self.q: list[list[float]] = []
        self.dq: list[list[float]] = []

    def add(self, topic: str, msg) -> None:  # type: ignore[no-untyped-def]
        st = msg.header.stamp
        if topic == "/ft_sensor/wrench":
            self.tw.append(st.sec * 1_000_000_000 + st.nanosec)
            f, m = msg.wrench.force, msg.wrench.torque
            self.w.append((f.x, f.y, f.z, m.x, m.y, m.z))
        else:
            self.tj.append(st.sec * 1_000_000_000 + st.nanosec)
            idx = [list(msg.name).index(j) for j in UR5_JOINTS]
            self.q.append([msg.position[i] for i in idx])
            self.dq.append([msg.velocity[i] for i in idx] if len(msg.velocity) else [])

    def arrays(self):  # type: ignore[no-untyped-def]
        return tuple(np.array(x) for x in (self.tw, self.w, self.tj, self.q, self.dq))


def mcap_ros2_arrays(path: Path):  # type: ignore[no-untyped-def]
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    acc = _Arrays()
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, ch, _, msg in reader.iter_decoded_messages(
            topics=["/ft_sensor/wrench", "/joint_states"]
        ):
            acc.add(ch.topic, msg)
    return acc.arrays()


def rosbags_arrays(path: Path):  # type: ignore[no-untyped-def]
    from rosbags.highlevel import AnyReader

    acc = _Arrays()
    with AnyReader([path]) as r:
        conns = [c for c in r.connections if c.topic in ("/ft_sensor/wrench", "/joint_states")]
        for c, _, raw in r.messages(connections=conns):
            acc.add(c.topic, r.typestore.deserialize_cdr(raw, c.msgtype))
    return acc.arrays()


def decompress_floor(path: Path) -> int:
    """zstd-decompress every chunk of the file (walking the records), nothing else."""
    import zstandard

    dec = zstandard.ZstdDecompressor()
    data = memoryview(path.read_bytes())
    pos, total = 8, 0
    while pos + 9 <= len(data):
        op = data[pos]
        length = struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            body = pos + 9
            usize = struct.unpack_from("<Q", data, body + 16)[0]
            clen_s = struct.unpack_from("<I", data, body + 28)[0]
            rec = body + 32 + clen_s
            rlen = struct.unpack_from("<Q", data, rec)[0]
            total += len(dec.decompress(data[rec + 8 : rec + 8 + rlen], max_output_size=usize))
        elif op in (0x0F, 0x02):
            break
        pos += 9 + length
    return total


def per_message_pipeline(path: Path) -> int:
    """What a user writes: mcap_ros2 decoding, then a Pinocchio RNEA per frame."""
    import pinocchio as pin

    tw, w, tj, q, dq = mcap_ros2_arrays(path)
    model = pin.buildModelFromXML(bundled_urdf("ur5_ft.urdf"), pin.JointModelFreeFlyer())
    model.gravity.linear = np.array([0.0, 0.0, -G0])
    data = model.createData()
    if dq.shape[1] == 0:  # messages without velocities: the positions' differences
        dq = np.gradient(q, tj * 1e-9, axis=0)
    qi = np.array([np.interp(tw, tj, q[:, k]) for k in range(6)]).T
    dqi = np.array([np.interp(tw, tj, dq[:, k]) for k in range(6)]).T
    ddq = np.gradient(dqi, tw * 1e-9, axis=0)
    qq, vv, aa = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    ext = np.empty_like(w)
    for k in range(len(tw)):
        qq[7:], vv[6:], aa[6:] = qi[k], dqi[k], ddq[k]
        ext[k] = w[k] + pin.rnea(model, data, qq, vv, aa)[:6]
    ext -= np.median(ext[:1000], axis=0)
    return int(np.sum(np.linalg.norm(ext[:, :3], axis=1) > 2.0))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--session", type=Path, help="use this session instead of making one")
    ap.add_argument("--skip-e2e", action="store_true")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    path = args.session or Path(tmp.name) / f"bench_{args.minutes:g}min.mcap"
    if args.session is None:
        print(f"writing a {args.minutes:g}-minute session …", file=sys.stderr)
        write_session(path, args.minutes)
    size = path.stat().st_size
    tune_heap(size)  # the heap policy `ftlog analyze` sets for a session of this size

    t_read, (rec, ours) = timed(lambda: ftlog_arrays(path), 3)
    t_frames, _ = timed(lambda: build_frames(rec.wrench, rec.joints, UR5_JOINTS), 3)
    out = Path(tmp.name) / "out"
    t_e2e, _ = timed(lambda: analyze_to(path, out), 2)  # what `ftlog analyze` runs
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t_floor, nbytes = timed(lambda: decompress_floor(path), 3)
    t_ros2, theirs = timed(lambda: mcap_ros2_arrays(path))
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    t_rosbags, theirs2 = timed(lambda: rosbags_arrays(path))
    for a, b in zip(ours, theirs2, strict=True):
        np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))

    n_w, n_j = len(ours[0]), len(ours[2])
    print(
        f"session: {args.minutes:g} min, {n_w} WrenchStamped + {n_j} JointState, "
        f"{size / 2**20:.1f} MiB zstd ({nbytes / 2**20:.1f} MiB uncompressed)"
    )
    t_table = t_read + t_frames
    print(f"ftlog read into arrays           {t_read:8.3f} s")
    print(f"ftlog read into the frame table  {t_table:8.3f} s")
    print(
        f"mcap_ros2 iter_decoded_messages  {t_ros2:8.3f} s   ftlog is "
        f"{t_ros2 / t_read:6.1f}× faster into arrays, {t_ros2 / t_table:6.1f}× into the "
        "frame table (target ≥ 80×)"
    )
    print(
        f"rosbags AnyReader+deserialize    {t_rosbags:8.3f} s   ftlog is "
        f"{t_rosbags / t_read:6.1f}× faster into arrays, {t_rosbags / t_table:6.1f}× into the "
        "frame table (target ≥ 30×)"
    )
    print(
        f"zstd decompression only (floor)  {t_floor:8.3f} s   ftlog takes "
        f"{t_read / t_floor:6.2f}× the floor into arrays, {t_table / t_floor:6.2f}× into the "
        "frame table (target ≤ 2.5×)"
    )
    print(f"ftlog peak RSS (read + analyze)  {rss:8.0f} MiB")
    if not args.skip_e2e:
        t_peer, _ = timed(lambda: per_message_pipeline(path))
        print(f"ftlog analyze, end to end        {t_e2e:8.3f} s")
        print(
            f"per-message pipeline (mcap_ros2 + Pinocchio loop) {t_peer:8.3f} s   ftlog is "
            f"{t_peer / t_e2e:6.1f}× faster (target ≥ 30×)"
        )


if __name__ == "__main__":
    main()
