"""Transforms from ``/tf_static`` and ``/tf`` (``tf2_msgs/TFMessage``): where a sensor
driver's frame sits on the robot when the wrench's ``frame_id`` is not a URDF link.

Messages are parsed one by one (a recording holds few static transforms; of ``/tf`` the
first ``MAX_TF_MESSAGES`` are read). An edge ``parent → child`` is ``parent_T_child``. A
frame is resolved by a breadth-first walk over the edges (either direction, each frame
visited once, so a cycle in a broken TF tree cannot loop) to the nearest frame the URDF
knows; static edges are preferred, and a dynamic edge is used only when it does not move.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import Pose
from ftlog.io.decode import DecodeError, message_reader

__all__ = [
    "MAX_TF_MESSAGES",
    "MAX_TRANSFORMS",
    "MOVES_M",
    "TF_TOPICS",
    "TF_TYPES",
    "TfEdge",
    "decode_tf",
    "fixed_edges",
    "quat_to_matrix",
    "resolve",
    "wrench_in",
]

TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage")
TF_TOPICS = ("/tf_static", "/tf")
MAX_TF_MESSAGES = 5000
MAX_TRANSFORMS = 10_000
MOVES_M = 1e-6  # a dynamic edge whose translation moves more than this is not fixed


@dataclass(frozen=True)
class TfEdge:
    """``parent_T_child`` from one TransformStamped."""

    parent: str
    child: str
    pose: Pose
    static: bool


def quat_to_matrix(x: float, y: float, z: float, w: float) -> NDArray[np.float64]:
    """Rotation matrix of a (normalized) quaternion."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not math.isfinite(n):
        raise DecodeError("a transform with a zero or non-finite quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def decode_tf(data: bytes, encoding: str, static: bool) -> list[TfEdge]:
    """The transforms of one TFMessage payload (``cdr`` or ``ros1``)."""
    r = message_reader(data, encoding)
    n = r.count(4)
    if n > MAX_TRANSFORMS:
        raise DecodeError("too many transforms in one message")
    out = []
    for _ in range(n):
        if encoding != "cdr":
            r.take("I", 4)  # seq
        r.take("i", 4)
        r.take("I", 4)
        parent = r.string().lstrip("/")
        child = r.string().lstrip("/")
        off, _ = r.f64_array(7)
        v = np.frombuffer(data, r.pre + "f8", 7, off)
        if not np.isfinite(v).all():
            raise DecodeError("a transform with NaN/inf")
        pose = Pose(quat_to_matrix(*(float(c) for c in v[3:])), v[:3].astype(float).copy())
        out.append(TfEdge(parent, child, pose, static))
    return out


def fixed_edges(edges: list[TfEdge]) -> list[TfEdge]:
    """One edge per (parent, child): the static one, else a dynamic one that stays put."""
    static = {(e.parent, e.child): e for e in edges if e.static}
    dyn: dict[tuple[str, str], list[TfEdge]] = {}
    for e in edges:
        if not e.static:
            dyn.setdefault((e.parent, e.child), []).append(e)
    out = dict(static)
    for key, es in dyn.items():
        if key in out:
            continue
        t = np.array([e.pose.translation for e in es])
        if float(np.ptp(t, axis=0).max()) <= MOVES_M:
            out[key] = es[0]
    return list(out.values())


def _inverse(p: Pose) -> Pose:
    rt = p.rotation.T
    return Pose(rt, -rt @ p.translation)


def resolve(frame: str, known: set[str], edges: list[TfEdge]) -> tuple[str, Pose, int] | None:
    """The frame of ``known`` nearest ``frame`` through the fixed TF edges, with
    ``known_T_frame`` and the number of hops; None when no path exists."""
    frame = frame.lstrip("/")
    adj: dict[str, list[tuple[str, Pose]]] = {}
    for e in fixed_edges(edges):
        # stepping parent -> child composes parent_T_child; child -> parent its inverse
        adj.setdefault(e.child, []).append((e.parent, e.pose))
        adj.setdefault(e.parent, []).append((e.child, _inverse(e.pose)))
    # walk from ``frame``: cur_T_frame accumulated as we move to neighbours
    seen = {frame}
    queue: deque[tuple[str, Pose, int]] = deque([(frame, Pose(), 0)])
    while queue:
        cur, cur_T_frame, hops = queue.popleft()
        if cur in known and hops:
            return cur, cur_T_frame, hops
        for nxt, nxt_T_cur in adj.get(cur, []):
            if nxt in seen:
                continue
            seen.add(nxt)
            queue.append((nxt, nxt_T_cur.compose(cur_T_frame), hops + 1))
    return None


def wrench_in(link_T_frame: Pose, wrench: NDArray[np.float64]) -> NDArray[np.float64]:
    """A wrench (N, 6) measured in a frame, moments about its origin, expressed in the link
    frame with moments about the link's origin: ``F_l = R F``, ``M_l = R M + p × F_l``."""
    r, p = link_T_frame.rotation, link_T_frame.translation
    f = wrench[:, :3] @ r.T
    m = wrench[:, 3:] @ r.T + np.cross(p, f)
    return np.hstack([f, m])
