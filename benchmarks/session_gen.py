"""Write long synthetic ROS 2 MCAP sessions quickly (for the reader and memory benchmarks).

A UR5 on a base sensor moves along sinusoids; the wrench is its predicted reading plus a
contact every 10 s, noise and a bias; JointState at 500 Hz, WrenchStamped at 1 kHz, zstd
chunks as ROS 2 recorders write them (mcap's own writer). Payloads are packed with struct
into templates serialized by rosbags (the layout reference), which is what makes minutes of
data take seconds to write.
"""

from __future__ import annotations

import argparse
import struct
import sys
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from ftlog.dynamics.model import build_model
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.dynamics.urdf import parse_urdf
from ftlog.io.decode import joint_layout_cdr
from ftlog.sim.scenarios import UR5_JOINTS, bundled_urdf

T0 = 1_765_000_000_000_000_000


def write_session(path: Path, minutes: float, seed: int = 0, split_minutes: int = 0) -> Path:
    """Write the session to ``path``; with ``split_minutes``, into the folder ``path`` as
    files of that many minutes each (``part_000.mcap`` …), as a recorder that splits its
    output by duration does (the robot description in the first)."""
    rng = np.random.default_rng(seed)
    text = bundled_urdf("ur5_ft.urdf")
    model = build_model(parse_urdf(text), "ft_sensor")
    n_w = int(minutes * 60 * 1000)
    q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
    amp = rng.uniform(0.2, 0.4, 6)
    f = rng.uniform(0.05, 0.2, 6)

    def piece(k0: int, k1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stamps, positions, velocities and wrenches of wrench samples [k0, k1)."""
        t_w = np.arange(k0, k1, dtype=np.int64) * 1_000_000 + T0
        s_w = (t_w - T0) * 1e-9
        arg = 2 * np.pi * f * s_w[:, None]
        q = q0 + amp * np.sin(arg)
        dq = amp * 2 * np.pi * f * np.cos(arg)
        ddq = -amp * (2 * np.pi * f) ** 2 * np.sin(arg)
        w = sensor_wrench(model, q, dq, ddq) + np.array([2.0, -1.0, 3.0, 0.1, -0.05, 0.02])
        w += rng.normal(0, 1, w.shape) * [0.2, 0.2, 0.2, 0.01, 0.01, 0.01]
        first = 5.0 + 10.0 * np.ceil((s_w[0] - 5.0) / 10.0)
        for c0 in np.arange(first, min(s_w[-1], n_w * 1e-3 - 1.0), 10.0):
            m = (s_w >= c0) & (s_w < c0 + 0.3)  # a 60 N, 300 ms push every 10 s
            u = (s_w[m] - c0) / 0.3
            fz = 60 * np.sin(np.pi * u) ** 2
            w[m, 0] += fz * 0.3
            w[m, 2] += fz
            w[m, 3] += 0.4 * fz
        return t_w, q, dq, w

    ts = get_typestore(Stores.ROS2_HUMBLE)
    ty = ts.types
    hdr = ty["std_msgs/msg/Header"](ty["builtin_interfaces/msg/Time"](0, 0), "ft_sensor")
    v3 = ty["geometry_msgs/msg/Vector3"]
    tmpl_w = bytearray(
        ts.serialize_cdr(
            ty["geometry_msgs/msg/WrenchStamped"](
                hdr, ty["geometry_msgs/msg/Wrench"](v3(0, 0, 0), v3(0, 0, 0))
            ),
            "geometry_msgs/msg/WrenchStamped",
        )
    )
    hdr_j = ty["std_msgs/msg/Header"](ty["builtin_interfaces/msg/Time"](0, 0), "")
    tmpl_j = bytearray(
        ts.serialize_cdr(
            ty["sensor_msgs/msg/JointState"](
                hdr_j, UR5_JOINTS, np.zeros(6), np.zeros(6), np.zeros(0)
            ),
            "sensor_msgs/msg/JointState",
        )
    )
    # where rosbags put the numbers (checked below by rosbags' own deserializer)
    w_off = len(tmpl_w) - 48
    lay = joint_layout_cdr(bytes(tmpl_j))
    (p_off, _), (v_off, _), _ = lay.arrays
    stamp = struct.Struct("<iI")
    six = struct.Struct("<6d")

    def open_writer(file: Path) -> tuple[Any, Writer, dict[str, int]]:
        fh = open(file, "wb")  # noqa: SIM115 - closed when the next part begins
        wr = Writer(fh, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        wr.start(profile="ros2", library="ftlog-benchmark")
        ids = {}
        for topic, typ in (
            ("/robot_description", "std_msgs/msg/String"),
            ("/joint_states", "sensor_msgs/msg/JointState"),
            ("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped"),
        ):
            sid = wr.register_schema(
                typ, "ros2msg", ts.generate_msgdef(typ, ros_version=2)[0].encode()
            )
            ids[topic] = wr.register_channel(topic, "cdr", sid)
        return fh, wr, ids

    if split_minutes:
        path.mkdir(parents=True, exist_ok=True)
    fh, wr, ids = open_writer(path / "part_000.mcap" if split_minutes else path)
    wr.add_message(
        ids["/robot_description"],
        log_time=T0,
        publish_time=T0,
        sequence=0,
        data=bytes(ts.serialize_cdr(ty["std_msgs/msg/String"](text), "std_msgs/msg/String")),
    )
    step = 60_000  # a minute of samples at a time: memory stays bounded at any length
    for k0 in range(0, n_w, step):
        if split_minutes and k0 and (k0 // step) % split_minutes == 0:
            wr.finish()
            fh.close()
            fh, wr, ids = open_writer(path / f"part_{k0 // step // split_minutes:03d}.mcap")
        t_w, q, dq, w = piece(k0, min(k0 + step, n_w))
        for i in range(len(t_w)):
            k = k0 + i
            t = int(t_w[i])
            stamp.pack_into(tmpl_w, 4, t // 1_000_000_000, t % 1_000_000_000)
            six.pack_into(tmpl_w, w_off, *w[i])
            wr.add_message(
                ids["/ft_sensor/wrench"],
                log_time=t + 300_000,
                publish_time=t + 300_000,
                sequence=k,
                data=bytes(tmpl_w),
            )
            if k % 2 == 0:
                stamp.pack_into(tmpl_j, 4, t // 1_000_000_000, t % 1_000_000_000)
                six.pack_into(tmpl_j, p_off, *q[i])
                six.pack_into(tmpl_j, v_off, *dq[i])
                wr.add_message(
                    ids["/joint_states"],
                    log_time=t + 300_000,
                    publish_time=t + 300_000,
                    sequence=k,
                    data=bytes(tmpl_j),
                )
        if (k0 // step) % 10 == 9:
            print(f"  wrote {k0 + step}/{n_w} wrench samples", file=sys.stderr)
    wr.finish()
    fh.close()
    probe = ts.deserialize_cdr(bytes(tmpl_j), "sensor_msgs/msg/JointState")
    last = (n_w - 1) // 2 * 2 - k0  # the last joint sample, in the last piece
    assert np.array_equal(probe.position, q[last]) and np.array_equal(probe.velocity, dq[last])
    assert probe.header.stamp.sec == int(t_w[last]) // 1_000_000_000
    probe_w = ts.deserialize_cdr(bytes(tmpl_w), "geometry_msgs/msg/WrenchStamped")
    assert probe_w.wrench.torque.z == w[-1, 5]
    return path


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--split-minutes", type=int, default=0, help="a folder of files this many minutes each"
    )
    a = ap.parse_args()
    write_session(a.out, a.minutes, split_minutes=a.split_minutes)
