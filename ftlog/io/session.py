"""Read any supported recording into a :class:`~ftlog.io.recording.Recording`.

Formats: MCAP (ROS 2 CDR or ROS 1 encoding; any compression, chunked or not, with or
without summary and indexes) through ftlog's own container reader; ROS 1 bags and ROS 2 bag
folders (sqlite3 or MCAP storage, one or several files) through rosbags' readers. Payloads
of every format go through the same bulk decoders (:mod:`ftlog.io.decode`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.batch import Batch
from ftlog.io.decode import (
    LAYOUTS,
    Decoded,
    DecodeError,
    Layout,
    combine,
    decode_batch,
    decode_string,
)
from ftlog.io.mcap_container import ChannelInfo, scan_mcap
from ftlog.io.paths import recordings_in
from ftlog.io.recording import (
    ANY_WRENCH_TYPES,
    JOINT_TYPES,
    STRING_TYPES,
    UNNAMED,
    UNSTAMPED_WRENCH_TYPES,
    WRENCH_TYPES,
    JointStream,
    Recording,
    TopicInfo,
    WrenchStream,
)
from ftlog.io.sniff import sniff
from ftlog.io.stamps import repeats, spread_equal_stamps
from ftlog.io.tf import MAX_TF_MESSAGES, TF_TOPICS, TF_TYPES, TfEdge, decode_tf
from ftlog.storage.url import is_url, redact

__all__ = [
    "JOIN_PERIODS",
    "JOIN_SHARE",
    "ROBOT_DESCRIPTION",
    "JointTopicShape",
    "Paths",
    "Progress",
    "RawSession",
    "RawTopic",
    "WrenchChooser",
    "decoded",
    "description_text",
    "header_stamps",
    "is_wanted",
    "joint_topic_shape",
    "kind_of",
    "log_times",
    "merge_raw",
    "open_bag",
    "payload_encoding",
    "predecode",
    "read_raw",
    "read_raw_bag",
    "read_raw_mcap",
    "read_session",
    "session_files",
    "session_paths",
    "session_sources",
    "tf_edges",
    "to_recording",
    "topic_infos",
    "wrench_stream",
]

ROBOT_DESCRIPTION = "/robot_description"
Progress = Callable[[str], None]


@dataclass
class RawTopic:
    """One topic's messages, undecoded."""

    topic: str
    type: str
    encoding: str  # "cdr" or "ros1"
    batches: list[Batch] = field(default_factory=list)
    log_ns: list[NDArray[np.int64]] = field(default_factory=list)
    decoded: list[Decoded] = field(default_factory=list)  # batches decoded while reading

    @property
    def count(self) -> int:
        return sum(len(x) for x in self.log_ns)

    def merged(self) -> Batch:
        """All batches as one."""
        return Batch.concat(self.batches)


@dataclass
class RawSession:
    """A recording before decoding: every topic (payloads only for the ones ftlog uses)."""

    path: str
    format: str
    topics: dict[str, RawTopic]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    partial: str | None = None


def payload_encoding(message_encoding: str) -> str:
    """The decoders' name (``ros1`` or ``cdr``) of a channel's MCAP ``message_encoding``."""
    return "ros1" if message_encoding.startswith("ros1") else "cdr"


def kind_of(msgtype: str) -> str | None:
    """The decoder a message type goes to: ``wrench``, ``wrench_raw`` (unstamped),
    ``joints``, or None."""
    if msgtype in WRENCH_TYPES:
        return "wrench"
    if msgtype in UNSTAMPED_WRENCH_TYPES:
        return "wrench_raw"
    return "joints" if msgtype in JOINT_TYPES else None


def is_wanted(topic: str, msgtype: str) -> bool:
    """Whether ftlog reads the payloads of a topic: the wrench and joint streams (any topic
    of their types), TF and the robot description (of their topic names and types). Of
    the other topics only the log times are kept."""
    return (
        kind_of(msgtype) is not None
        or (topic in TF_TOPICS and msgtype in TF_TYPES)
        or (topic == ROBOT_DESCRIPTION and msgtype in STRING_TYPES)
    )


def predecode(ch: ChannelInfo, batch: Batch) -> Decoded | None:
    """A batch of an MCAP channel's messages decoded, or None for a type ftlog does not
    decode in bulk (TF, the robot description): :func:`~ftlog.io.mcap_container.scan_mcap`'s
    ``predecode``."""
    kind = kind_of(ch.schema_name)
    return (
        None if kind is None else decode_batch(batch, kind, payload_encoding(ch.message_encoding))
    )


def read_raw_mcap(p: str | Path, say: Progress, scan: Callable[..., Any] = scan_mcap) -> RawSession:
    """An MCAP recording's topics, the wanted ones' batches decoded while reading.

    Parameters
    ----------
    p : str or Path
        The file (or, with ``scan``, what ``scan`` reads).
    say : callable
        Progress lines.
    scan : callable, optional
        :func:`~ftlog.io.mcap_container.scan_mcap`, or one with its arguments and result
        (:mod:`ftlog.io.remote`: an object in a store by ranged reads).
    """

    def prog(pos: int, size: int) -> None:
        say(f"read {pos / 2**20:.0f} of {size / 2**20:.0f} MiB")

    decoded: dict[int, list[Decoded]] = {}

    def sink(ch: ChannelInfo, batch: Batch, pre: Decoded | None) -> bool:
        result = pre if pre is not None else predecode(ch, batch)
        if result is None:
            return False
        decoded.setdefault(ch.id, []).append(result)
        return True

    res = scan(p, lambda c: is_wanted(c.topic, c.schema_name), prog, sink, predecode)
    topics: dict[str, RawTopic] = {}
    for cid, ch in res.channels.items():
        rt = topics.setdefault(
            ch.topic, RawTopic(ch.topic, ch.schema_name, payload_encoding(ch.message_encoding))
        )
        rt.log_ns += res.log_ns.get(cid, [])
        rt.batches += res.batches.get(cid, [])
        rt.decoded += decoded.get(cid, [])
    fmt = "mcap-" + ("ros1" if any(t.encoding == "ros1" for t in topics.values()) else "ros2")
    partial = None
    problems = list(res.problems)
    if res.truncated_at is not None:
        n = sum(t.count for t in topics.values())
        last = max((int(x.max()) for t in topics.values() for x in t.log_ns if len(x)), default=0)
        partial = (
            f"partial: {n} messages up to {last} ns, file cut at byte "
            f"{res.truncated_at} of {res.file_size}"
        )
    if res.bad_chunks:
        problems.append(f"{res.bad_chunks} damaged chunks skipped")
    return RawSession(str(p), fmt, topics, res.metadata, problems, partial)


def open_bag(p: Path, kind: str) -> Any:
    """rosbags' reader of a ``rosbag1`` or ``rosbag2`` (not yet opened), or one line why
    not."""
    try:
        if kind == "rosbag1":
            from rosbags.rosbag1 import Reader as Reader1

            return Reader1(p)
        from rosbags.rosbag2 import Reader as Reader2

        return Reader2(p)
    except Exception as exc:
        raise ReaderError(f"{p}: cannot open the bag ({type(exc).__name__}: {exc})") from None


def read_raw_bag(p: Path, kind: str, say: Progress) -> RawSession:
    """A ROS bag's topics through rosbags' readers: ``kind`` ``rosbag1`` (a ROS 1 bag file)
    or ``rosbag2`` (a ROS 2 bag folder; one with a ``-wal`` file beside its database is
    read from a temporary copy); ``say`` gets progress lines."""
    if kind == "rosbag2" and any(p.glob("*-wal")):
        # an unfinished recording: SQLite would fold the WAL into the database on opening,
        # so it is read from a temporary copy and the input stays as it is
        with tempfile.TemporaryDirectory(prefix="ftlog-bag-") as tmp:
            copy = Path(tmp) / p.name
            shutil.copytree(p, copy)
            raw = read_raw_bag(copy, "rosbag2-copy", say)
        raw.path = str(p)
        raw.problems.insert(
            0,
            f"{p}: a -wal file beside the database (an unfinished "
            "recording); read through a temporary copy",
        )
        return raw
    kind = "rosbag2" if kind == "rosbag2-copy" else kind
    reader = open_bag(p, kind)
    topics: dict[str, RawTopic] = {}
    problems: list[str] = []
    enc = "ros1" if kind == "rosbag1" else "cdr"
    try:
        with reader:
            conns = list(reader.connections)
            for c in conns:
                topics.setdefault(c.topic, RawTopic(c.topic, c.msgtype, enc))
            want = {c.id for c in conns if is_wanted(c.topic, c.msgtype)}
            payloads: dict[str, list[bytes]] = {c.topic: [] for c in conns}
            logs: dict[str, list[int]] = {c.topic: [] for c in conns}
            for n, (c, ts, raw) in enumerate(reader.messages(), 1):
                logs[c.topic].append(int(ts))
                if c.id in want:
                    payloads[c.topic].append(bytes(raw))
                if n % 500_000 == 0:
                    say(f"read {n} messages")
    except ReaderError:
        raise
    except Exception as exc:
        problems.append(f"the bag could not be read to its end ({type(exc).__name__}: {exc})")
    for t, rt in topics.items():
        rt.log_ns = [np.asarray(logs.get(t, []), np.int64)]
        if payloads.get(t):
            rt.batches = [Batch.from_payloads(payloads[t], logs[t])]
    return RawSession(str(p), "ros1-bag" if kind == "rosbag1" else "ros2-bag", topics, {}, problems)


def read_raw(path: str | Path, progress: Progress | None = None) -> RawSession:
    """Read every topic of a recording (payloads of the ones ftlog decodes); a URL through
    :mod:`ftlog.io.remote`."""
    say = progress or (lambda _m: None)
    if is_url(path):
        from ftlog.io.remote import read_raw_url

        raw: RawSession = read_raw_url(str(path), say)
        return raw
    p = Path(path)
    kind = sniff(p)
    if kind == "mcap":
        return read_raw_mcap(p, say)
    if kind == "a ROS 1 bag":
        return read_raw_bag(p, "rosbag1", say)
    if kind == "a ROS 2 bag folder":
        return read_raw_bag(p, "rosbag2", say)
    if kind == "an SQLite database":
        raise ReaderError(
            f"{p}: is an SQLite database, a ROS 2 bag file? give the bag's folder "
            "(with its metadata.yaml)"
        )
    raise ReaderError(
        f"{p}: is {kind}, not a recording (ftlog reads MCAP files, ROS 1 bags "
        "and ROS 2 bag folders)"
    )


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


def header_stamps(
    d: Decoded, log: NDArray[np.int64], topic: str, warnings: list[str]
) -> NDArray[np.int64]:
    """The messages' times.

    Parameters
    ----------
    d : Decoded
        A topic's messages, decoded.
    log : ndarray of int64, shape (M,)
        Their log times (ns), in the same order.
    topic : str
        Its name, for the warning.
    warnings : list of str
        Gets a line when messages of a stamped type are stamped 0.

    Returns
    -------
    ndarray of int64, shape (M,)
        The header stamps (ns); the log time where a stamp is 0 (a driver that leaves the
        header empty, as Franka's state controller does; or a type without a header).
    """
    zero = d.stamp_ns == 0
    if not zero.any():
        return d.stamp_ns
    stamped = any(lay.stamp_off >= 0 for lay in d.layouts)
    n_zero = int((zero & d.ok).sum())
    if stamped and n_zero:
        warnings.append(
            f"{topic}: {n_zero} of {int(d.ok.sum())} messages are stamped 0 (an empty header): "
            "timed by their log time instead"
        )
    out: NDArray[np.int64] = np.where(zero, log, d.stamp_ns)
    return out


def log_times(rt: RawTopic) -> NDArray[np.int64]:
    """The log times (ns) of a topic's messages, in the order of its decoded messages
    (those decoded while reading, or its batches'): shape (M,)."""
    logs = [x for x in rt.log_ns if len(x)] if rt.decoded else [b.log_ns for b in rt.batches]
    if not logs:
        return np.zeros(0, np.int64)
    return np.concatenate(logs)


def decoded(rt: RawTopic, kind: str) -> Decoded:
    """The topic's messages decoded (while reading, or now)."""
    if rt.decoded:
        return combine(rt.decoded)
    return decode_batch(rt.batches, kind, rt.encoding)


def _decode_topic(
    rt: RawTopic, kind: str, warnings: list[str], d: Decoded | None = None
) -> tuple[Decoded, NDArray[np.int64]]:
    """The topic decoded (``d``, when it already is), its log times, and a warning for what
    did not decode."""
    d = decoded(rt, kind) if d is None else d
    if not d.ok.all():
        warnings.append(
            f"{rt.topic}: {int((~d.ok).sum())} messages did not decode and were skipped"
        )
    return d, log_times(rt)


def wrench_stream(rt: RawTopic, warnings: list[str]) -> WrenchStream:
    """A wrench topic's samples: decoded, timed by their stamps (:func:`header_stamps`),
    the non-finite ones masked, sorted by stamp (samples recorded twice dropped, stamps
    that repeat in runs spread evenly), with a line in ``warnings`` for each of those.

    Raises
    ------
    ReaderError
        The frame_id changes, or fewer than two samples are usable.
    """
    d, log = _decode_topic(rt, kind_of(rt.type) or "wrench", warnings)
    frames = sorted({lay.frame_id for lay in d.layouts})
    if len(frames) > 1:
        raise ReaderError(f"{rt.topic}: the wrench changes frame_id ({', '.join(frames)})")
    if len(d.layouts) == 1:
        w = d.values[0][0]
    else:
        w = np.full((len(log), 6), np.nan)
        for li in range(len(d.layouts)):
            rows = d.layout_id == li
            w[rows] = d.values[li][0][rows]
    t = header_stamps(d, log, rt.topic, warnings)
    # NaN and ±inf propagate through the sum; unlike ftlog.rows.finite_rows, finite values
    # whose sum overflows (~1e308: no sensor's) are masked too, as they would overflow the
    # detection's running sums
    with np.errstate(over="ignore", invalid="ignore"):
        finite = np.isfinite(w @ np.ones(6))
    keep = d.ok & finite
    n_bad = int((d.ok & ~finite).sum())
    if n_bad:
        warnings.append(f"{rt.topic}: {n_bad} samples with NaN/inf masked")
    if not keep.all():
        t, w = t[keep], w[keep]
    if len(t) > 1 and not bool((np.diff(t) > 0).all()):
        n_back = int(np.sum(np.diff(t) < 0))
        if n_back:
            warnings.append(f"{rt.topic}: {n_back} stamps go backwards; samples sorted by stamp")
        order = np.argsort(t, kind="stable")
        t, (w,), twice, tick_ns = _recorded_once(t[order], [w[order]])
        if twice:
            warnings.append(
                f"{rt.topic}: {twice} samples repeat the stamp and reading before "
                "(recorded twice): the first kept"
            )
        if tick_ns:
            warnings.append(
                f"{rt.topic}: the stamps repeat in runs (a clock that ticks every "
                f"{tick_ns * 1e-6:.3g} ms): each run spread evenly up to the next stamp"
            )
    if len(t) < 2:
        raise ReaderError(f"the wrench topic {rt.topic} has fewer than two usable samples")
    return WrenchStream(rt.topic, frames[0] if frames else "", t, w)


def _layout_names(lay: Layout) -> tuple[str, ...]:
    """A layout's joint names; ``#0``, ``#1``… for a message with positions and no names
    (mapped onto the URDF's joints later, when the model is known)."""
    names, npos = lay.names, lay.arrays[0][1]
    if not names and npos:
        return tuple(f"{UNNAMED}{i}" for i in range(npos))
    return names


def _recorded_once(
    t: NDArray[np.int64], values: list[NDArray[np.float64]]
) -> tuple[NDArray[np.int64], list[NDArray[np.float64]], int, float]:
    """One publisher's samples in stamp order (``t`` (M,) sorted, ``values`` (M, …) each):
    those recorded twice (the stamp and every value again; NaN equal to NaN) dropped, and
    runs of equal stamps that remain spread up to the next stamp
    (:func:`ftlog.io.stamps.spread_equal_stamps`). Returns the stamps, the values, how
    many were recorded twice and the coarse clock's tick (ns; 0.0: none)."""
    again = np.zeros(len(t), bool)
    again[1:] = t[1:] == t[:-1]
    for v in values:
        again[1:] &= repeats(np.nan_to_num(v, nan=np.inf))[1:]
    if again.any():
        t, values = t[~again], [v[~again] for v in values]
    t, tick = spread_equal_stamps(t)
    return t, values, int(again.sum()), tick


def _per_publisher(
    t: NDArray[np.int64],
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    publisher: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], int, float]:
    """Each publisher's (``publisher`` (M,): its messages' name set) messages read once
    (:func:`_recorded_once`: those recorded twice dropped, a coarse clock's runs of equal
    stamps spread). Publishers that stamp
    the same instants keep them (:func:`_merge_stamps` joins them). Returns the arrays (in
    publisher order), how many were recorded twice, and the coarsest clock's tick (ns; 0.0
    where no publisher's stamps repeat)."""
    parts = []
    twice, tick = 0, 0.0
    for g in np.unique(publisher):
        rows = np.flatnonzero(publisher == g)
        rows = rows[np.argsort(t[rows], kind="stable")]
        tg, (pg, vg), twice_g, tick_g = _recorded_once(t[rows], [pos[rows], vel[rows]])
        twice, tick = twice + twice_g, max(tick, tick_g)
        parts.append((tg, pg, vg))
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
        twice,
        tick,
    )


def _merge_stamps(
    t: NDArray[np.int64], pos: NDArray[np.float64], vel: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], int]:
    """Rows sorted by stamp (``t`` must be sorted) with rows of one stamp merged: per joint
    the first message that carries it (several publishers stamping the same instant).
    Returns the merged arrays and how many per-joint samples were true duplicates."""
    new = np.ones(len(t), bool)
    new[1:] = t[1:] != t[:-1]
    if new.all():
        return t, pos, vel, 0
    gid = np.cumsum(new) - 1
    n_g = int(gid[-1]) + 1
    p_out = np.full((n_g, pos.shape[1]), np.nan)
    v_out = np.full((n_g, pos.shape[1]), np.nan)
    dups = 0
    for c in range(pos.shape[1]):
        rows = np.flatnonzero(np.isfinite(pos[:, c]))
        g, first = np.unique(gid[rows], return_index=True)
        dups += len(rows) - len(g)
        p_out[g, c] = pos[rows[first], c]
        v_out[g, c] = vel[rows[first], c]
    return t[new], p_out, v_out, dups


def _joints(rt: RawTopic, warnings: list[str], d: Decoded | None = None) -> JointStream:
    d, log = _decode_topic(rt, "joints", warnings, d)
    lay_names = [_layout_names(lay) for lay in d.layouts]
    names: list[str] = []
    for ln in lay_names:
        names += [n for n in ln if n not in names]
    m = len(log)
    keep = d.ok.copy()
    bad_len = 0
    no_vel = 0
    one = len(d.layouts) == 1 and list(lay_names[0]) == names
    if one and d.layouts[0].arrays[0][1] == len(names):
        # the usual recording: one layout, names in order (rows not decoded are NaN)
        pos = d.values[0][0]
        vel = (
            d.values[0][1]
            if d.layouts[0].arrays[1][1] == len(names)
            else np.full((m, len(names)), np.nan)
        )
        no_vel = 0 if d.layouts[0].arrays[1][1] == len(names) else m
    else:
        pos = np.full((m, len(names)), np.nan)
        vel = np.full((m, len(names)), np.nan)
    for li, lay in enumerate([] if one and d.layouts[0].arrays[0][1] == len(names) else d.layouts):
        rows = np.flatnonzero(d.layout_id == li)
        cols = np.array([names.index(n) for n in lay_names[li]], np.int64)
        (_, npos), (_, nvel), _ = lay.arrays
        if npos != len(lay_names[li]) or npos == 0:
            keep[rows] = False
            bad_len += rows.size
            continue
        pos[np.ix_(rows, cols)] = d.values[li][0][rows]
        if nvel == npos:
            vel[np.ix_(rows, cols)] = d.values[li][1][rows]
        else:
            no_vel += rows.size
    if bad_len:
        warnings.append(
            f"{rt.topic}: {bad_len} messages whose positions do not match their names were dropped"
        )
    if no_vel and no_vel < int(keep.sum()):
        warnings.append(f"{rt.topic}: {no_vel} messages carry no velocities")
    name_sets = {frozenset(ln) for ln in lay_names if ln}
    if len(name_sets) == 1 and len({ln for ln in lay_names if ln}) > 1:
        warnings.append(
            f"{rt.topic}: the joint names or their order change "
            f"({len({ln for ln in lay_names if ln})} orders); mapped by name"
        )
    t, lid = header_stamps(d, log, rt.topic, warnings), d.layout_id
    if not keep.all():
        t, pos, vel, lid = t[keep], pos[keep], vel[keep], lid[keep]
    declared = np.zeros(pos.shape, bool)  # the message names the joint
    for li, ln in enumerate(lay_names):
        if ln:
            cols = np.array([names.index(n) for n in ln], np.intp)
            if len(d.layouts) == 1:  # every row (a column at a time: np.ix_ is slow)
                declared[:, cols] = True
            else:
                declared[np.ix_(np.flatnonzero(lid == li), cols)] = True
    # (the tests below go a column at a time: a reduction over the short axis is slower)
    finite = np.isfinite(pos)
    bad = np.zeros(len(pos), bool)
    for c in range(pos.shape[1]):
        bad |= declared[:, c] & ~finite[:, c]
    n_bad = int(bad.sum())
    if n_bad:
        warnings.append(
            f"{rt.topic}: {n_bad} messages carry NaN/inf positions; those joints are "
            "interpolated from their other samples"
        )
    # each joint's own samples must go forwards: several publishers interleave their stamps
    back_all = int(np.sum(np.diff(t) < 0))  # for every joint that every message carries
    n_back = max(
        (
            back_all if finite[:, c].all() else int(np.sum(np.diff(t[finite[:, c]]) < 0))
            for c in range(pos.shape[1])
        ),
        default=0,
    )
    if n_back:
        warnings.append(f"{rt.topic}: {n_back} stamps go backwards; samples sorted by stamp")
    tick_ns = 0.0
    if len(t) > 1 and not bool((np.diff(t) > 0).all()):
        sets = list(dict.fromkeys(frozenset(ln) for ln in lay_names))  # a publisher each
        publisher = np.array([sets.index(frozenset(ln)) for ln in lay_names], np.int64)
        t, pos, vel, n_twice, tick_ns = _per_publisher(t, pos, vel, publisher[lid])
        if n_twice:
            warnings.append(
                f"{rt.topic}: {n_twice} messages repeat the stamp and values before (recorded "
                "twice, or two recorders merged): the first kept"
            )
        if tick_ns:
            warnings.append(
                f"{rt.topic}: the stamps repeat in runs of new positions (a clock that ticks "
                f"every {tick_ns * 1e-6:.3g} ms): each run spread evenly up to the next stamp, "
                "then timed on the controller's clock"
            )
        order = np.argsort(t, kind="stable")
        t, pos, vel = t[order], pos[order], vel[order]
        t, pos, vel, n_dup = _merge_stamps(t, pos, vel)
        if n_dup:
            warnings.append(f"{rt.topic}: {n_dup} duplicate stamps dropped")
    if len(t) < 2:
        raise ReaderError(f"the JointState topic {rt.topic} has fewer than two usable messages")
    return JointStream(rt.topic, t, names, pos, vel, tick_ns)


def topic_infos(raw: RawSession) -> list[TopicInfo]:
    """Type, count and log-time range of every topic."""
    out = []
    for rt in raw.topics.values():
        logs = [x for x in rt.log_ns if len(x)]
        lo = min((int(x.min()) for x in logs), default=0)
        hi = max((int(x.max()) for x in logs), default=0)
        out.append(TopicInfo(rt.topic, rt.type, rt.count, lo, hi))
    return out


Paths = str | Path | Sequence[str | Path]
#: picks one of several wrench topics: given [(topic, frame_id)] and the recorded robot
#: description, the topic to use, or None to leave the choice to the user
WrenchChooser = Callable[[list[tuple[str, str]], str | None], str | None]


def session_paths(path: Paths) -> list[Path]:
    """One path or several, as a list of recordings (a session may be recorded into several
    files; one path that is a folder of them stands for them, see :func:`session_files`)."""
    if isinstance(path, str | Path):
        found = session_files(Path(path))
        return found if isinstance(found, list) else [found]
    out = [Path(p) for p in path]
    if len(out) == 1:
        return session_paths(out[0])
    if not out:
        raise ReaderError("no recording given")
    return out


def session_sources(path: Paths) -> list[str | Path]:
    """:func:`session_paths`, where any of them may be a URL (a recording, or a prefix
    holding the several files of one session, see :func:`ftlog.io.remote.session_urls`)."""
    if is_url(path):
        from ftlog.io.remote import session_urls

        return list(session_urls(str(path)))
    if isinstance(path, str | Path):
        return list(session_paths(path))
    items = list(path)
    if len(items) == 1 or not any(is_url(p) for p in items):
        return session_sources(items[0]) if len(items) == 1 else list(session_paths(items))
    return [str(p) if is_url(p) else Path(p) for p in items]


def session_files(path: Path) -> Path | list[Path]:
    """A session given as one path: a recording, or a folder holding the several files of
    one session (a folder that is not a ROS 2 bag: split ROS 1 bags, or joints and wrench
    recorded apart), whose recordings are read together."""
    if not path.is_dir() or (path / "metadata.yaml").exists():
        return path
    files = recordings_in(path)
    if not files:
        raise ReaderError(f"{path}: a folder with no recording (.mcap, .bag, ROS 2 bag folder)")
    return files


def merge_raw(raws: list[RawSession]) -> RawSession:
    """Several files of one session as one: topics of the same name joined (their messages
    decoded file by file, so the files may differ in encoding), metadata and problems
    pooled. Time order is restored when the streams are built."""
    if len(raws) == 1:
        return raws[0]
    topics: dict[str, RawTopic] = {}
    for raw in raws:
        for name, rt in raw.topics.items():
            kind = kind_of(rt.type)
            have = topics.get(name)
            if have is not None and have.type != rt.type:
                raise ReaderError(
                    f"{name}: type {have.type} in one file, {rt.type} in {raw.path}: "
                    "not one session"
                )
            if have is None:
                have = topics[name] = RawTopic(name, rt.type, rt.encoding)
            if kind is not None and (rt.batches or rt.decoded):
                have.decoded.append(decoded(rt, kind))
                have.log_ns.append(log_times(rt))
            else:  # /tf_static, /robot_description: every file's messages (the last wins)
                have.log_ns += rt.log_ns
                have.batches = have.batches + rt.batches
    metadata: dict[str, dict[str, str]] = {}
    for raw in raws:
        metadata.update(raw.metadata)
    problems = [f"{r.path}: {p}" for r in raws for p in r.problems]
    partial = "; ".join(f"{r.path}: {r.partial}" for r in raws if r.partial) or None
    fmts = sorted({r.format for r in raws})
    return RawSession(
        " + ".join(r.path for r in raws), "+".join(fmts), topics, metadata, problems, partial
    )


def read_session(
    path: Paths,
    wrench_topic: str | None = None,
    joints_topic: str | None = None,
    progress: Progress | None = None,
    choose_wrench: WrenchChooser | None = None,
) -> Recording:
    """Read the wrench and joint streams, the robot description and the metadata of a
    recording, or of one session recorded into several files (merged by time).

    Parameters
    ----------
    path : a recording, or several files of one session
    wrench_topic, joints_topic : str, optional
        The topics to use (default: the only one of its type).
    choose_wrench : callable, optional
        Picks among several wrench topics when ``wrench_topic`` is not given.

    Raises
    ------
    ReaderError
        One line naming the file and what is wrong with it.
    """
    paths = session_sources(path)
    p = paths[0]
    try:
        raws = []
        for p in paths:
            raws.append(read_raw(p, progress))
        return to_recording(merge_raw(raws), wrench_topic, joints_topic, choose_wrench)
    except ReaderError:
        raise
    except MemoryError:
        raise ReaderError(f"{p}: out of memory while reading") from None
    except Exception as exc:  # a damaged file must never escape as a traceback
        if os.environ.get("FTLOG_DEBUG"):
            raise
        raise ReaderError(redact(f"{p}: damaged recording ({type(exc).__name__}: {exc})")) from None


def _frame_id(rt: RawTopic) -> str:
    """The ``frame_id`` of a wrench topic's first message ("" when unstamped)."""
    kind = kind_of(rt.type)
    if kind != "wrench":
        return ""
    for d in rt.decoded:
        if d.layouts:
            return d.layouts[0].frame_id
    for b in rt.batches:
        if len(b):
            try:
                return LAYOUTS[(kind, rt.encoding)](b.payload(0)).frame_id
            except DecodeError:
                return ""
    return ""


def description_text(raw: RawSession, warnings: list[str]) -> str | None:
    rd = raw.topics.get(ROBOT_DESCRIPTION)
    if rd is None or rd.type not in STRING_TYPES or not rd.batches:
        return None
    b = rd.merged()
    try:
        return decode_string(b.payload(len(b) - 1), rd.encoding)
    except DecodeError:
        warnings.append(f"{ROBOT_DESCRIPTION}: the message did not decode")
        return None


def tf_edges(raw: RawSession, warnings: list[str]) -> list[TfEdge]:
    """Every transform of ``/tf_static`` and the first ``MAX_TF_MESSAGES`` of ``/tf``."""
    edges: list[TfEdge] = []
    bad = 0
    for topic in TF_TOPICS:
        rt = raw.topics.get(topic)
        if rt is None or rt.type not in TF_TYPES:
            continue
        n = 0
        for b in rt.batches:
            for k in range(len(b)):
                if n >= MAX_TF_MESSAGES:
                    break
                n += 1
                try:
                    edges += decode_tf(b.payload(k), rt.encoding, topic == "/tf_static")
                except DecodeError:
                    bad += 1
    if bad:
        warnings.append(f"{bad} TF messages did not decode and were skipped")
    return edges


def to_recording(
    raw: RawSession,
    wrench_topic: str | None,
    joints_topic: str | None,
    choose_wrench: WrenchChooser | None = None,
    velocities_topic: str | None = None,
) -> Recording:
    """The recording of a raw session: the wrench and joint streams picked (or joined), the
    robot description and TF.

    Parameters
    ----------
    raw : RawSession
    wrench_topic, joints_topic : str or None
        The topics to use (None: the only one of its type; several JointState topics are
        joined when one holds the positions and the other the velocities).
    choose_wrench : callable, optional
        Picks among several wrench topics when ``wrench_topic`` is None.
    velocities_topic : str, optional
        Joins the velocities of this topic to ``joints_topic``'s positions.

    Raises
    ------
    ReaderError
        A topic is missing or ambiguous, or a stream is unusable.
    """
    warnings = list(raw.problems)
    if raw.partial:
        warnings.insert(0, raw.partial)
    desc = description_text(raw, warnings)
    found = [t for t, r in raw.topics.items() if r.type in ANY_WRENCH_TYPES]
    if wrench_topic is None and len(found) > 1:
        cands = [(t, _frame_id(raw.topics[t])) for t in found]
        pick = choose_wrench(cands, desc) if choose_wrench is not None else None
        if pick is None:
            listed = ", ".join(f"{t} (frame {f or 'none'})" for t, f in cands)
            raise ReaderError(f"several wrench topics ({listed}); choose one with --wrench-topic")
        wrench_topic = pick
    wt = _pick("wrench", found, wrench_topic, "--wrench-topic")
    joint_topics = [t for t, r in raw.topics.items() if r.type in JOINT_TYPES]
    if not joint_topics and joints_topic is None:
        held = ", ".join(f"{t} ({r.type})" for t, r in list(raw.topics.items())[:8])
        raise ReaderError(
            "the recording has no sensor_msgs/JointState topic: ftlog needs the joints' "
            f"positions (it holds: {held or 'no topics'})"
        )
    notes: list[str] = []
    wstream = wrench_stream(raw.topics[wt], warnings)
    if joints_topic is None and len(joint_topics) > 1:
        jstream = _joined_joints(raw, joint_topics, warnings, notes)
    elif joints_topic is not None and velocities_topic is not None:
        jstream = _joined_joints(raw, [joints_topic, velocities_topic], warnings, notes)
    else:
        jt = _pick("JointState", joint_topics, joints_topic, "--joints-topic")
        jstream = _joints(raw.topics[jt], warnings)
    return Recording(
        raw.path,
        raw.format,
        topic_infos(raw),
        wstream,
        jstream,
        desc,
        raw.metadata,
        warnings,
        tf_edges(raw, warnings),
        notes=notes,
    )


@dataclass(frozen=True)
class JointTopicShape:
    """What a JointState topic's messages carry: ``messages``, and the most ``positions``,
    ``velocities`` and joint ``names`` any of them has."""

    topic: str
    messages: int
    positions: int
    velocities: int
    names: int

    def text(self) -> str:
        vel = f"{self.velocities} velocities" if self.velocities else "no velocities"
        named = f"{self.names} names" if self.names else "no names"
        return (
            f"{self.topic} ({self.messages} messages: {self.positions} positions, {vel}, {named})"
        )


def joint_topic_shape(rt: RawTopic, d: Decoded | None = None) -> JointTopicShape:
    """:class:`JointTopicShape` of one JointState topic (``d``: its messages decoded; by
    default decoded now, or taken from the reading)."""
    d = decoded(rt, "joints") if d is None else d
    lays = [lay for li, lay in enumerate(d.layouts) if (d.ok & (d.layout_id == li)).any()]
    return JointTopicShape(
        rt.topic,
        int(d.ok.sum()),
        max((lay.arrays[0][1] for lay in lays), default=0),
        max((lay.arrays[1][1] for lay in lays), default=0),
        max((len(lay.names) for lay in lays), default=0),
    )


#: joined topics' messages pair up when their times are within this fraction of the
#: positions' median period, for at least ``JOIN_SHARE`` of the positions' messages
JOIN_PERIODS = 0.5
JOIN_SHARE = 0.95


def _joined_joints(
    raw: RawSession, topics: list[str], warnings: list[str], notes: list[str]
) -> JointStream:
    """Several JointState topics and none named: positions on one and velocities on another
    (as Franka's state controller records them), of the same joints at the same instants,
    joined into one stream (a note in ``notes``); anything else is an error that names each
    topic and how to choose."""
    missing = [t for t in topics if t not in raw.topics]
    if missing:
        raise ReaderError(f"no JointState topic {missing[0]} in the recording")
    decs = {t: decoded(raw.topics[t], "joints") for t in topics}
    shapes = [joint_topic_shape(raw.topics[t], decs[t]) for t in topics]
    listed = "; ".join(s.text() for s in shapes)
    refuse = ReaderError(
        f"several JointState topics: {listed}; choose one with --joints-topic "
        "(ftlog joins two only when one carries the positions and the other the velocities "
        "of the same joints at the same instants)"
    )
    pos = [s for s in shapes if s.positions and not s.velocities]
    vel = [s for s in shapes if s.velocities and not s.positions]
    if len(shapes) != 2 or len(pos) != 1 or len(vel) != 1:
        raise refuse
    if pos[0].positions != vel[0].velocities:
        raise refuse
    js = _joints(raw.topics[pos[0].topic], warnings, decs[pos[0].topic])
    rv = raw.topics[vel[0].topic]
    d, log = _decode_topic(rv, "joints", warnings, decs[rv.topic])
    t = header_stamps(d, log, rv.topic, warnings)
    n = len(js.names)
    v = np.full((len(t), n), np.nan)
    for li, lay in enumerate(d.layouts):
        nvel = lay.arrays[1][1]
        names = lay.names or tuple(f"{UNNAMED}{i}" for i in range(nvel))
        if nvel != len(names) or set(names) != set(js.names):
            raise refuse
        rows = np.flatnonzero(d.ok & (d.layout_id == li))
        cols = np.array([js.names.index(x) for x in names], np.intp)
        v[np.ix_(rows, cols)] = d.values[li][1][rows]
    good = np.isfinite(v).all(axis=1)
    order = np.argsort(t[good], kind="stable")
    t, v = t[good][order], v[good][order]
    if len(t) < 2:
        raise refuse
    k = np.clip(np.searchsorted(t, js.t_ns), 1, len(t) - 1)
    k = np.where(np.abs(t[k - 1] - js.t_ns) <= np.abs(t[k] - js.t_ns), k - 1, k)
    gap = np.abs(t[k] - js.t_ns)
    period = float(np.median(np.diff(js.t_ns)))
    near = gap <= JOIN_PERIODS * period
    if near.mean() < JOIN_SHARE:
        raise refuse
    js.velocity = np.full_like(js.position, np.nan)
    js.velocity[near] = v[k[near]]
    js.velocity_topic = rv.topic
    notes.append(
        f"joint positions from {pos[0].topic} and velocities from {vel[0].topic} joined "
        f"({int(near.sum())} of {len(near)} messages paired within "
        f"{float(gap[near].max()) * 1e-6:.3g} ms; --joints-topic to use one alone)"
    )
    return js
