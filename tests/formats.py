"""Rewrite a fixture session in every format ftlog reads, with each format's own writer
(mcap's writer, rosbags' ROS 1 and ROS 2 writers): the reference the readers are tested on."""

from __future__ import annotations

import shutil
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

TS2 = get_typestore(Stores.ROS2_HUMBLE)
TS1 = get_typestore(Stores.ROS1_NOETIC)
# tf2_msgs is not among rosbags' bundled ROS 1 types: its one-line definition
TS1.register(
    get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
)
TYPES = ("geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/JointState", "std_msgs/msg/String")


def load(src: Path, until_ns: int | None = None) -> list[tuple[str, str, int, bytes]]:
    """(topic, type, log time, CDR payload) of a ROS 2 MCAP, in log-time order."""
    out = []
    with open(src, "rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=True):
            if until_ns is not None and msg.log_time >= until_ns:
                continue
            out.append((channel.topic, schema.name, msg.log_time, bytes(msg.data)))
    return out


def _to_ros1(typename: str, cdr: bytes, seq: int) -> bytes:
    m = TS2.deserialize_cdr(cdr, typename)
    t1 = TS1.types
    v3 = t1["geometry_msgs/msg/Vector3"]
    if typename == "std_msgs/msg/String":
        return bytes(TS1.serialize_ros1(t1[typename](m.data), typename))
    if typename == "geometry_msgs/msg/Wrench":
        msg = t1[typename](
            v3(m.force.x, m.force.y, m.force.z), v3(m.torque.x, m.torque.y, m.torque.z)
        )
        return bytes(TS1.serialize_ros1(msg, typename))
    if typename == "tf2_msgs/msg/TFMessage":
        tfs = []
        for k, ts in enumerate(m.transforms):
            tr, rot = ts.transform.translation, ts.transform.rotation
            tfs.append(
                t1["geometry_msgs/msg/TransformStamped"](
                    t1["std_msgs/msg/Header"](
                        seq + k,
                        t1["builtin_interfaces/msg/Time"](
                            ts.header.stamp.sec, ts.header.stamp.nanosec
                        ),
                        ts.header.frame_id,
                    ),
                    ts.child_frame_id,
                    t1["geometry_msgs/msg/Transform"](
                        v3(tr.x, tr.y, tr.z),
                        t1["geometry_msgs/msg/Quaternion"](rot.x, rot.y, rot.z, rot.w),
                    ),
                )
            )
        return bytes(TS1.serialize_ros1(t1[typename](tfs), typename))
    hdr = t1["std_msgs/msg/Header"](
        seq,
        t1["builtin_interfaces/msg/Time"](m.header.stamp.sec, m.header.stamp.nanosec),
        m.header.frame_id,
    )
    if typename == "geometry_msgs/msg/WrenchStamped":
        w = m.wrench
        msg = t1[typename](
            hdr,
            t1["geometry_msgs/msg/Wrench"](
                v3(w.force.x, w.force.y, w.force.z), v3(w.torque.x, w.torque.y, w.torque.z)
            ),
        )
    else:
        msg = t1[typename](hdr, m.name, m.position, m.velocity, m.effort)
    return bytes(TS1.serialize_ros1(msg, typename))


def write_mcap(
    msgs: list[tuple[str, str, int, bytes]],
    dst: Path,
    *,
    ros1: bool = False,
    compression: CompressionType = CompressionType.ZSTD,
    chunked: bool = True,
    indexes: bool = True,
    summary: bool = True,
    chunk_size: int = 1 << 20,
) -> Path:
    with open(dst, "wb") as fh:
        w = Writer(
            fh,
            chunk_size=chunk_size,
            compression=compression,
            use_chunking=chunked,
            index_types=IndexType.ALL if indexes else IndexType.NONE,
            use_statistics=summary,
            use_summary_offsets=summary,
            repeat_channels=summary,
            repeat_schemas=summary,
        )
        w.start(profile="ros1" if ros1 else "ros2", library="test")
        ids: dict[str, int] = {}
        for k, (topic, typ, log, data) in enumerate(msgs):
            if topic not in ids:
                ts = TS1 if ros1 else TS2
                text = ts.generate_msgdef(typ, ros_version=1 if ros1 else 2)[0]
                name = typ.replace("/msg/", "/") if ros1 else typ
                sid = w.register_schema(name, "ros1msg" if ros1 else "ros2msg", text.encode())
                ids[topic] = w.register_channel(topic, "ros1" if ros1 else "cdr", sid)
            payload = _to_ros1(typ, data, k) if ros1 else data
            w.add_message(ids[topic], log_time=log, data=payload, publish_time=log, sequence=k)
        w.finish()
    return dst


def write_rosbag1(msgs: list[tuple[str, str, int, bytes]], dst: Path, compression: str) -> Path:
    from rosbags.rosbag1 import Writer as Writer1

    w = Writer1(dst)
    if compression:
        w.set_compression(getattr(Writer1.CompressionFormat, compression.upper()))
    with w:
        conns = {}
        for k, (topic, typ, log, data) in enumerate(msgs):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS1)
            w.write(conns[topic], log, _to_ros1(typ, data, k))
    return dst


def write_rosbag2(
    msgs: list[tuple[str, str, int, bytes]], dst: Path, storage: str, files: int = 1
) -> Path:
    """A ROS 2 bag folder; with ``files`` > 1 the messages are split over several storage
    files listed in one metadata.yaml (as a recorder splitting by size does)."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from ruamel.yaml import YAML

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    parts = []
    n = len(msgs)
    for i in range(files):
        part = dst.parent / f"{dst.name}_part{i}"
        with Writer2(part, version=9, storage_plugin=plugin) as w:
            conns = {}
            for topic, typ, log, data in msgs[i * n // files : (i + 1) * n // files]:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=TS2)
                w.write(conns[topic], log, data)
        parts.append(part)
    if files == 1:
        parts[0].rename(dst)
        return dst
    yaml = YAML(typ="safe")
    metas = [yaml.load((p / "metadata.yaml").read_text()) for p in parts]
    info = metas[0]["rosbag2_bagfile_information"]
    dst.mkdir()
    paths = []
    for i, (p, m) in enumerate(zip(parts, metas, strict=True)):
        mi = m["rosbag2_bagfile_information"]
        for rel in mi["relative_file_paths"]:
            new = f"{dst.name}_{i}{Path(rel).suffix}"
            shutil.move(p / rel, dst / new)
            paths.append(new)
        shutil.rmtree(p)
    counts: dict[str, int] = {}
    for m in metas:
        for t in m["rosbag2_bagfile_information"]["topics_with_message_count"]:
            counts[t["topic_metadata"]["name"]] = (
                counts.get(t["topic_metadata"]["name"], 0) + t["message_count"]
            )
    for t in info["topics_with_message_count"]:
        t["message_count"] = counts[t["topic_metadata"]["name"]]
    start = min(
        m["rosbag2_bagfile_information"]["starting_time"]["nanoseconds_since_epoch"] for m in metas
    )
    end = max(
        m["rosbag2_bagfile_information"]["starting_time"]["nanoseconds_since_epoch"]
        + m["rosbag2_bagfile_information"]["duration"]["nanoseconds"]
        for m in metas
    )
    info["starting_time"]["nanoseconds_since_epoch"] = start
    info["duration"]["nanoseconds"] = end - start
    info["message_count"] = sum(m["rosbag2_bagfile_information"]["message_count"] for m in metas)
    info["relative_file_paths"] = paths
    info["files"] = [
        {**f, "path": paths[i]}
        for i, f in enumerate(f for m in metas for f in m["rosbag2_bagfile_information"]["files"])
    ]
    with open(dst / "metadata.yaml", "w") as fh:
        YAML().dump(metas[0], fh)
    return dst
