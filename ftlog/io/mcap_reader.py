"""Read a ROS 2 MCAP recording (CDR) into a :class:`~ftlog.io.recording.Recording`."""

from __future__ import annotations

import struct
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from ftlog.errors import ReaderError
from ftlog.io.cdr import CdrError, decode_joint_state, decode_string, decode_wrench_batch
from ftlog.io.recording import (
    JOINT_TYPES,
    STRING_TYPES,
    WRENCH_TYPES,
    JointStream,
    Recording,
    TopicInfo,
    WrenchStream,
)
from ftlog.io.sniff import sniff

ROBOT_DESCRIPTION = "/robot_description"


def _pick(kind: str, found: list[str], wanted: str | None, option: str) -> str:
    if wanted is not None:
        if wanted not in found:
            raise ReaderError(
                f"{option} {wanted}: no such {kind} topic (found: {', '.join(found) or 'none'})"
            )
        return wanted
    if not found:
        raise ReaderError(f"no {kind} topic in the recording; name one with {option}")
    if len(found) > 1:
        raise ReaderError(f"several {kind} topics ({', '.join(found)}); choose one with {option}")
    return found[0]


def _stamp_or_log(stamp: np.ndarray, log: np.ndarray) -> np.ndarray:
    return np.where(stamp == 0, log, stamp)


def _sorted(t: np.ndarray, what: str, warnings: list[str]) -> np.ndarray:
    """Stable order by stamp, duplicates dropped; says how many were moved or dropped."""
    order = np.argsort(t, kind="stable")
    n_back = int(np.sum(np.diff(t) < 0))
    if n_back:
        warnings.append(f"{what}: {n_back} stamps go backwards; samples sorted by stamp")
    ts = t[order]
    keep = np.ones(len(ts), bool)
    keep[1:] = np.diff(ts) > 0
    n_dup = int(np.sum(~keep))
    if n_dup:
        warnings.append(f"{what}: {n_dup} duplicate stamps dropped")
    return order[keep]


def read_mcap(
    path: str | Path, wrench_topic: str | None = None, joints_topic: str | None = None
) -> Recording:
    """Read the wrench and joint streams, the robot description and the metadata.

    Parameters
    ----------
    path : path to an ``.mcap`` file (opened read-only)
    wrench_topic, joints_topic : str, optional
        Override the choice by message type.

    Raises
    ------
    ReaderError
        One line naming the file and what is wrong with it.
    """
    p = Path(path)
    kind = sniff(p)
    if kind != "mcap":
        raise ReaderError(f"{p}: this is {kind}, not an MCAP file")
    try:
        return _read(p, wrench_topic, joints_topic)
    except ReaderError:
        raise
    except (OSError, MemoryError) as exc:
        raise ReaderError(f"{p}: cannot read: {exc}") from None
    except Exception as exc:  # the mcap library raises many kinds on damaged files
        raise ReaderError(f"{p}: damaged MCAP ({type(exc).__name__}: {exc})") from None


def _read(p: Path, wrench_topic: str | None, joints_topic: str | None) -> Recording:
    from mcap.reader import make_reader

    warnings: list[str] = []
    payloads: dict[str, list[bytes]] = defaultdict(list)
    logs: dict[str, list[int]] = defaultdict(list)
    topics: dict[str, TopicInfo] = {}
    robot_description: str | None = None
    metadata: dict[str, dict[str, str]] = {}
    with open(p, "rb") as fh:
        reader: Any = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            info = topics.get(channel.topic)
            stype = schema.name if schema is not None else ""
            if info is None:
                info = topics[channel.topic] = TopicInfo(
                    channel.topic, stype, 0, message.log_time, message.log_time
                )
            info.count += 1
            info.first_ns = min(info.first_ns, message.log_time)
            info.last_ns = max(info.last_ns, message.log_time)
            if stype in WRENCH_TYPES or stype in JOINT_TYPES:
                payloads[channel.topic].append(message.data)
                logs[channel.topic].append(message.log_time)
            elif channel.topic == ROBOT_DESCRIPTION and stype in STRING_TYPES:
                try:
                    robot_description = decode_string(message.data)
                except CdrError:
                    warnings.append(f"{ROBOT_DESCRIPTION}: a message did not decode")
        fh.seek(0)
        try:
            for rec in make_reader(fh).iter_metadata():
                metadata[rec.name] = dict(rec.metadata)
        except Exception:  # metadata is optional; a damaged summary must not stop the read
            warnings.append("the metadata records could not be read")

    wt = _pick(
        "WrenchStamped",
        [t for t, i in topics.items() if i.type in WRENCH_TYPES],
        wrench_topic,
        "--wrench-topic",
    )
    jt = _pick(
        "JointState",
        [t for t, i in topics.items() if i.type in JOINT_TYPES],
        joints_topic,
        "--joints-topic",
    )

    stamp, wrench, frames, ok = decode_wrench_batch(payloads[wt])
    if not ok.all():
        warnings.append(f"{wt}: {int((~ok).sum())} messages did not decode and were skipped")
    if len(frames) > 1:
        raise ReaderError(f"{wt}: the wrench changes frame_id ({', '.join(frames)})")
    t_w = _stamp_or_log(stamp[ok], np.asarray(logs[wt], np.int64)[ok])
    wrench = wrench[ok]
    finite = np.isfinite(wrench).all(1)
    if not finite.all():
        warnings.append(f"{wt}: {int((~finite).sum())} samples with NaN/inf masked")
    t_w, wrench = t_w[finite], wrench[finite]
    order = _sorted(t_w, wt, warnings)
    if order.size < 2:
        raise ReaderError(f"{p}: the wrench topic {wt} has fewer than two usable samples")
    wstream = WrenchStream(wt, frames[0] if frames else "", t_w[order], wrench[order])

    jstream = _joint_stream(jt, payloads[jt], np.asarray(logs[jt], np.int64), warnings)
    return Recording(
        str(p),
        "mcap-ros2",
        list(topics.values()),
        wstream,
        jstream,
        robot_description,
        metadata,
        warnings,
    )


def _joint_stream(
    topic: str, payloads: list[bytes], logs: np.ndarray, warnings: list[str]
) -> JointStream:
    stamps: list[int] = []
    sets: dict[tuple[str, ...], int] = {}
    ids: list[int] = []
    pos: list[np.ndarray] = []
    vel: list[np.ndarray] = []
    keep: list[int] = []
    bad = 0
    for k, data in enumerate(payloads):
        try:
            t, names, q, dq, _ = decode_joint_state(data)
        except (CdrError, struct.error):
            bad += 1
            continue
        stamps.append(t if t != 0 else int(logs[k]))
        ids.append(sets.setdefault(names, len(sets)))
        pos.append(q)
        vel.append(dq)
        keep.append(k)
    if bad:
        warnings.append(f"{topic}: {bad} messages did not decode and were skipped")
    if len(sets) > 1:
        warnings.append(
            f"{topic}: the joint name order changes ({len(sets)} orders); mapped by name"
        )
    t_arr = np.asarray(stamps, np.int64)
    if t_arr.size < 2:
        raise ReaderError(f"the JointState topic {topic} has fewer than two usable messages")
    order = _sorted(t_arr, topic, warnings)
    return JointStream(
        topic,
        t_arr[order],
        list(sets),
        np.asarray(ids, np.int64)[order],
        [pos[i] for i in order],
        [vel[i] for i in order],
    )
