"""``ftlog info``: what a recording holds and what is wrong with it, per topic.

For every topic: type, message count, rate and gaps (intervals longer than five median
periods, by log time). For the wrench and joint topics, from their decoded stamps as well:
duplicate and backward stamps, the stamp-minus-log-time offset, NaN/inf samples and runs of
a constant value (a saturated or frozen sensor: at least ``CONSTANT_RUN`` equal samples in a
row on one axis).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import parse_urdf
from ftlog.errors import ModelError
from ftlog.io.recording import ANY_WRENCH_TYPES, JOINT_TYPES
from ftlog.io.session import (
    Paths,
    RawSession,
    RawTopic,
    decoded,
    description_text,
    joint_topic_shape,
    kind_of,
    log_times,
    merge_raw,
    read_raw,
    session_sources,
    tf_edges,
)

__all__ = ["CONSTANT_RUN", "GAP_PERIODS", "render_info", "session_info"]

GAP_PERIODS = 5.0
CONSTANT_RUN = 20


def _gaps(t: NDArray[np.int64]) -> dict[str, Any]:
    if len(t) < 3:
        return {"rate_hz": None, "gaps": 0, "max_gap_s": None}
    d = np.diff(np.sort(t)).astype(np.float64)
    med = float(np.median(d))
    span = (t.max() - t.min()) * 1e-9
    big = d > GAP_PERIODS * med if med > 0 else np.zeros(len(d), bool)
    return {
        "rate_hz": (len(t) - 1) / span if span > 0 else None,
        "gaps": int(big.sum()),
        "max_gap_s": float(d.max()) * 1e-9,
    }


def _runs(x: NDArray[np.float64]) -> tuple[int, int]:
    """Runs of at least CONSTANT_RUN equal values in a row: (count, samples in them)."""
    if len(x) < CONSTANT_RUN:
        return 0, 0
    change = np.flatnonzero(np.diff(x) != 0) + 1
    bounds = np.concatenate(([0], change, [len(x)]))
    lengths = np.diff(bounds)
    long = lengths >= CONSTANT_RUN
    return int(long.sum()), int(lengths[long].sum())


def _stamp_stats(rt: RawTopic) -> dict[str, Any]:
    kind = kind_of(rt.type) or "joints"
    d = decoded(rt, kind)
    log_all = log_times(rt)
    out: dict[str, Any] = {"undecodable": int((~d.ok).sum())}
    st = d.stamp_ns[d.ok]
    log = log_all[d.ok]
    zero = st == 0
    out["zero_stamps"] = int(zero.sum())
    st = np.where(zero, log, st)
    diff = np.diff(st)
    out["duplicate_stamps"] = int((diff == 0).sum())
    out["backward_stamps"] = int((diff < 0).sum())
    off = (st - log)[~zero]
    out["stamp_minus_log_ms"] = (
        None
        if off.size == 0
        else {
            "median": float(np.median(off)) * 1e-6,
            "min": float(off.min()) * 1e-6,
            "max": float(off.max()) * 1e-6,
        }
    )
    out["stamp_gaps"] = _gaps(st)["gaps"]
    vals = [v for li in range(len(d.layouts)) for v in d.values[li] if v is not None and v.shape[1]]
    if kind == "wrench" and vals:
        w = np.full((len(log_all), 6), np.nan)
        for li in range(len(d.layouts)):
            rows = d.layout_id == li
            w[rows] = d.values[li][0][rows]
        w = w[d.ok]
        out["frame_id"] = sorted({lay.frame_id for lay in d.layouts})
        out["nan_inf"] = int((~np.isfinite(w)).any(axis=1).sum())
        runs = [_runs(w[:, i]) for i in range(6)]
        out["constant_runs"] = int(sum(r[0] for r in runs))
        out["constant_run_samples"] = int(sum(r[1] for r in runs))
    elif kind == "joints":
        unnamed = [li for li, lay in enumerate(d.layouts) if not lay.names and lay.arrays[0][1]]
        out["unnamed_messages"] = int((np.isin(d.layout_id, unnamed) & d.ok).sum())
        out["joint_orders"] = len({lay.names for lay in d.layouts})
        out["joints"] = sorted({n for lay in d.layouts for n in lay.names})
        n_nan = 0
        for li in range(len(d.layouts)):
            rows = d.layout_id == li
            for v in d.values[li]:
                if v.shape[1]:
                    n_nan += int((~np.isfinite(v[rows])).any(axis=1).sum())
        out["nan_inf"] = n_nan
    return out


def _quality(raw: RawSession, rows: list[dict[str, Any]]) -> list[str]:
    """What would stop ``ftlog analyze``, or change how it reads the recording: a line each
    (empty joint names, stamps of 0, a wrench frame neither the recorded description nor TF
    knows, several JointState topics or none)."""
    out: list[str] = []
    joints = [r for r in rows if r["type"] in JOINT_TYPES]
    wrenches = [r for r in rows if r["type"] in ANY_WRENCH_TYPES]
    if not joints:
        out.append("no sensor_msgs/JointState topic: analyze needs the joints' positions")
    if not wrenches:
        out.append("no wrench topic (geometry_msgs/WrenchStamped or Wrench): nothing to analyze")
    if len(joints) > 1:
        shapes = "; ".join(joint_topic_shape(raw.topics[r["topic"]]).text() for r in joints)
        out.append(
            f"several JointState topics: {shapes}; analyze joins a positions-only and a "
            "velocities-only topic of the same joints, else choose one with --joints-topic"
        )
    for r in joints:
        if r.get("unnamed_messages"):
            out.append(
                f"{r['topic']}: {r['unnamed_messages']} messages carry positions without joint "
                "names: analyze maps them onto the URDF's movable joints in order (those not "
                "held by --fixed-joint)"
            )
    for r in joints + wrenches:
        if r.get("zero_stamps"):
            out.append(
                f"{r['topic']}: {r['zero_stamps']} messages stamped 0: timed by their log time"
            )
    desc = description_text(raw, [])
    links: set[str] | None = None
    unread = ""
    if desc:
        try:
            links = set(parse_urdf(desc, "/robot_description").links)
        except ModelError as exc:
            unread = f" (the recorded one does not read: {exc})"
    tf = {f for e in tf_edges(raw, []) for f in (e.child, e.parent)}
    for r in wrenches:
        for frame in r.get("frame_id", []):
            name = frame.lstrip("/")
            if not name:
                out.append(f"{r['topic']}: the wrench names no frame: give --sensor-frame")
            elif links is None:
                out.append(
                    f"{r['topic']}: frame `{name}`, and no /robot_description to find it "
                    f"in{unread}: give the URDF with --urdf"
                )
            elif name not in links and name not in tf:
                out.append(
                    f"{r['topic']}: frame `{name}` is neither a link of the recorded "
                    "description nor a TF frame: give --sensor-frame LINK (and --sensor-pose)"
                )
    return out


def session_info(path: Paths) -> dict[str, Any]:
    """The ``ftlog info --json`` object of a recording (or of one session's files, merged)."""
    raw = merge_raw([read_raw(p) for p in session_sources(path)])
    topics = []
    starts, ends = [], []
    for rt in raw.topics.values():
        logs = [x for x in rt.log_ns if len(x)]
        t = np.concatenate(logs) if logs else np.zeros(0, np.int64)
        row: dict[str, Any] = {
            "topic": rt.topic,
            "type": rt.type,
            "encoding": rt.encoding,
            "count": len(t),
        }
        if len(t):
            row["first_ns"], row["last_ns"] = int(t.min()), int(t.max())
            starts.append(row["first_ns"])
            ends.append(row["last_ns"])
        row.update(_gaps(t))
        if (rt.batches or rt.decoded) and (rt.type in ANY_WRENCH_TYPES or rt.type in JOINT_TYPES):
            row.update(_stamp_stats(rt))
        topics.append(row)
    return {
        "path": raw.path,
        "format": raw.format,
        "quality": _quality(raw, topics),
        "start_ns": min(starts) if starts else None,
        "end_ns": max(ends) if ends else None,
        "duration_s": (max(ends) - min(starts)) * 1e-9 if starts else 0.0,
        "topics": topics,
        "metadata": sorted(raw.metadata),
        "partial": raw.partial,
        "problems": raw.problems,
    }


def render_info(info: dict[str, Any]) -> str:
    """Plain-text form of :func:`session_info`."""
    lines = [
        f"{info['path']}: {info['format']}, {info['duration_s']:.3f} s "
        f"({info['start_ns']} … {info['end_ns']} ns)"
    ]
    if info["partial"]:
        lines.append(f"  {info['partial']}")
    for p in info["problems"]:
        lines.append(f"  problem: {p}")
    for q in info["quality"]:
        lines.append(f"  check: {q}")
    for t in info["topics"]:
        rate = f"{t['rate_hz']:.1f} Hz" if t.get("rate_hz") else "-"
        line = f"  {t['topic']}  {t['type']}  {t['count']} msgs  {rate}  gaps {t['gaps']}"
        if "duplicate_stamps" in t:
            off = t["stamp_minus_log_ms"]
            line += (
                f"  dup {t['duplicate_stamps']}  back {t['backward_stamps']}"
                f"  nan {t.get('nan_inf', 0)}"
            )
            if off:
                line += f"  stamp-log {off['median']:.3f} ms"
            if t.get("constant_runs"):
                line += f"  constant runs {t['constant_runs']}"
        lines.append(line)
    if info["metadata"]:
        lines.append(f"  metadata: {', '.join(info['metadata'])}")
    return "\n".join(lines)
