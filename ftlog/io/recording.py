"""What a reader hands to the batch engine: streams of one recording, decoded, in SI units."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ModelError

WRENCH_TYPES = ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/WrenchStamped")
JOINT_TYPES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
STRING_TYPES = ("std_msgs/msg/String", "std_msgs/String")


@dataclass
class TopicInfo:
    """One channel of the recording."""

    topic: str
    type: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0


@dataclass
class WrenchStream:
    """Samples of a WrenchStamped topic, sorted by stamp.

    Attributes
    ----------
    t_ns : ndarray, shape (N,), int64
        ``header.stamp`` (log time where the stamp is zero).
    wrench : ndarray, shape (N, 6)
        fx, fy, fz (N), mx, my, mz (N·m) in ``frame_id``.
    """

    topic: str
    frame_id: str
    t_ns: NDArray[np.int64]
    wrench: NDArray[np.float64]


@dataclass
class JointStream:
    """Samples of a JointState topic, sorted by stamp; arrays are kept per message until the
    robot model says which joints are wanted (mapping is by name, never by order)."""

    topic: str
    t_ns: NDArray[np.int64]
    name_sets: list[tuple[str, ...]]
    name_id: NDArray[np.int64]
    position: list[NDArray[np.float64]]
    velocity: list[NDArray[np.float64]]

    def names(self) -> set[str]:
        """Every joint name any message carries."""
        return {n for s in self.name_sets for n in s}

    def matrices(
        self, joints: list[str]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Position and velocity of ``joints`` per message, by name.

        Returns
        -------
        q, dq : ndarray, shape (M, J)
            NaN where a message lacks the joint (or, for ``dq``, lacks velocities).
        has_velocity : ndarray, shape (M,), bool
        """
        missing = [j for j in joints if j not in self.names()]
        if missing:
            raise ModelError(
                f"the JointState topic {self.topic} has no state for URDF joints "
                f"{', '.join(missing)}; give the matching URDF with --urdf"
            )
        m, nj = len(self.t_ns), len(joints)
        q = np.full((m, nj), np.nan)
        dq = np.full((m, nj), np.nan)
        has_v = np.zeros(m, bool)
        for sid, names in enumerate(self.name_sets):
            rows = np.flatnonzero(self.name_id == sid)
            if rows.size == 0:
                continue
            cols = [names.index(j) if j in names else -1 for j in joints]
            src = np.array([c for c in cols if c >= 0], dtype=np.int64)
            dst = np.array([i for i, c in enumerate(cols) if c >= 0], dtype=np.int64)
            pos = [self.position[r] for r in rows]
            good = np.array([len(p) == len(names) for p in pos])
            if good.any():
                block = np.stack([p for p, g in zip(pos, good, strict=True) if g])
                q[np.ix_(rows[good], dst)] = block[:, src]
            vel = [self.velocity[r] for r in rows]
            vgood = np.array([len(v) == len(names) for v in vel]) & good
            if vgood.any():
                block = np.stack([v for v, g in zip(vel, vgood, strict=True) if g])
                dq[np.ix_(rows[vgood], dst)] = block[:, src]
                has_v[rows[vgood]] = True
        return q, dq, has_v


@dataclass
class Recording:
    """A decoded recording: its topics, the wrench and joint streams, the robot description
    it carries (if any), its metadata records and what went wrong while reading."""

    path: str
    format: str
    topics: list[TopicInfo]
    wrench: WrenchStream
    joints: JointStream
    robot_description: str | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def start_ns(self) -> int:
        return int(min(self.wrench.t_ns[0], self.joints.t_ns[0]))

    @property
    def end_ns(self) -> int:
        return int(max(self.wrench.t_ns[-1], self.joints.t_ns[-1]))
