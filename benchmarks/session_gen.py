"""Write long synthetic ROS 2 MCAP sessions quickly (for the reader and memory benchmarks).

A UR5 on a base sensor moves along sinusoids (or along any motion given in closed form,
see ``benchmarks/motion.py``); the wrench is its predicted reading plus a contact every
10 s, noise and a bias; JointState at 500 Hz, WrenchStamped at 1 kHz (or any two rates,
with or without velocities), zstd chunks as ROS 2 recorders write them (mcap's own
writer). Payloads are packed with struct into templates serialized by rosbags (the layout
reference), which is what makes minutes of data take seconds to write.
"""

from __future__ import annotations

import argparse
import struct
import sys
from collections.abc import Callable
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
#: the session's first joint positions (the UR5's, rad)
Q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
#: a joint motion in closed form: times (s, (N,)) -> q, dq, ddq (N, 6) each
Motion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
#: each contact's start: 5 s into the session, then every 10 s; each lasts 0.3 s
CONTACT_FIRST_S, CONTACT_EVERY_S, CONTACT_S = 5.0, 10.0, 0.3


def write_session(
    path: Path,
    minutes: float,
    seed: int = 0,
    split_minutes: int = 0,
    motion: Motion | None = None,
    wrench_hz: float = 1000.0,
    joint_hz: float = 500.0,
    velocities: bool = True,
    joint_noise: float = 0.0,
) -> Path:
    """Write the session to ``path``; with ``split_minutes``, into the folder ``path`` as
    files of that many minutes each (``part_000.mcap`` …), as a recorder that splits its
    output by duration does (the robot description in the first). ``motion`` (default: a
    sine per joint) is sampled at each message's stamp, ``wrench_hz`` and ``joint_hz`` apart;
    the JointState messages carry velocities when ``velocities``, and positions with white
    noise of ``joint_noise`` (rad)."""
    rng = np.random.default_rng(seed)
    text = bundled_urdf("ur5_ft.urdf")
    model = build_model(parse_urdf(text), "ft_sensor")
    n_w = int(minutes * 60 * wrench_hz)
    duration_s = minutes * 60.0
    q0 = Q0
    amp = rng.uniform(0.2, 0.4, 6)
    f = rng.uniform(0.05, 0.2, 6)

    def sines(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = 2 * np.pi * f * s[:, None]
        q = q0 + amp * np.sin(arg)
        dq = amp * 2 * np.pi * f * np.cos(arg)
        ddq = -amp * (2 * np.pi * f) ** 2 * np.sin(arg)
        return q, dq, ddq

    move = motion or sines

    def stamps(k0: int, k1: int, hz: float) -> np.ndarray:
        """The stamps (ns) of samples [k0, k1) of a stream at ``hz``."""
        k = np.arange(k0, k1, dtype=np.int64)
        if 1e9 % hz == 0:
            return k * int(1e9 // hz) + T0
        return np.round(k * (1e9 / hz)).astype(np.int64) + T0

    def piece(k0: int, k1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stamps, positions, velocities and wrenches of wrench samples [k0, k1)."""
        t_w = stamps(k0, k1, wrench_hz)
        s_w = (t_w - T0) * 1e-9
        q, dq, ddq = move(s_w)
        w = sensor_wrench(model, q, dq, ddq) + np.array([2.0, -1.0, 3.0, 0.1, -0.05, 0.02])
        w += rng.normal(0, 1, w.shape) * [0.2, 0.2, 0.2, 0.01, 0.01, 0.01]
        every = CONTACT_EVERY_S
        first = CONTACT_FIRST_S + every * np.ceil((s_w[0] - CONTACT_FIRST_S) / every)
        for c0 in np.arange(first, min(s_w[-1], duration_s - 1.0), every):
            m = (s_w >= c0) & (s_w < c0 + CONTACT_S)  # a 60 N, 300 ms push every 10 s
            u = (s_w[m] - c0) / CONTACT_S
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
                hdr_j, UR5_JOINTS, np.zeros(6), np.zeros(6 if velocities else 0), np.zeros(0)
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
    step = round(60 * wrench_hz)  # a minute at a time: memory stays bounded at any length
    m_done = 0  # joint samples written
    q_j = dq_j = t_j = np.zeros(0)
    for k0 in range(0, n_w, step):
        if split_minutes and k0 and (k0 // step) % split_minutes == 0:
            wr.finish()
            fh.close()
            fh, wr, ids = open_writer(path / f"part_{k0 // step // split_minutes:03d}.mcap")
        t_w, _, _, w = piece(k0, min(k0 + step, n_w))
        # the joint samples up to this piece's last wrench stamp (the stream at joint_hz)
        m_end = int(np.floor((int(t_w[-1]) - T0) * 1e-9 * joint_hz)) + 1
        t_j = stamps(m_done, m_end, joint_hz)
        t_j = t_j[t_j <= t_w[-1]]
        q_j, dq_j, _ = move((t_j - T0) * 1e-9)
        if joint_noise:
            q_j = q_j + rng.normal(0.0, joint_noise, q_j.shape)
        # one time line, a wrench before the joint state of the same stamp
        kind = np.concatenate((np.zeros(len(t_w), np.int8), np.ones(len(t_j), np.int8)))
        order = np.argsort(np.concatenate((t_w, t_j)), kind="stable")
        w_i = j_i = 0
        for is_joint in kind[order]:
            if not is_joint:
                k = k0 + w_i
                t = int(t_w[w_i])
                stamp.pack_into(tmpl_w, 4, t // 1_000_000_000, t % 1_000_000_000)
                six.pack_into(tmpl_w, w_off, *w[w_i])
                wr.add_message(
                    ids["/ft_sensor/wrench"],
                    log_time=t + 300_000,
                    publish_time=t + 300_000,
                    sequence=k,
                    data=bytes(tmpl_w),
                )
                w_i += 1
            else:
                t = int(t_j[j_i])
                stamp.pack_into(tmpl_j, 4, t // 1_000_000_000, t % 1_000_000_000)
                six.pack_into(tmpl_j, p_off, *q_j[j_i])
                if velocities:
                    six.pack_into(tmpl_j, v_off, *dq_j[j_i])
                wr.add_message(
                    ids["/joint_states"],
                    log_time=t + 300_000,
                    publish_time=t + 300_000,
                    sequence=m_done + j_i,
                    data=bytes(tmpl_j),
                )
                j_i += 1
        m_done += len(t_j)
        if (k0 // step) % 10 == 9:
            print(f"  wrote {k0 + step}/{n_w} wrench samples", file=sys.stderr)
    wr.finish()
    fh.close()
    probe = ts.deserialize_cdr(bytes(tmpl_j), "sensor_msgs/msg/JointState")
    assert np.array_equal(probe.position, q_j[-1])
    assert not velocities or np.array_equal(probe.velocity, dq_j[-1])
    assert probe.header.stamp.sec == int(t_j[-1]) // 1_000_000_000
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
