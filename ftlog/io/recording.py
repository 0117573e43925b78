"""What a reader hands to the batch engine: streams of one recording, decoded, in SI units."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ModelError
from ftlog.io.tf import TfEdge

__all__ = [
    "ANY_WRENCH_TYPES",
    "JOINT_TYPES",
    "STRING_TYPES",
    "UNNAMED",
    "UNSTAMPED_WRENCH_TYPES",
    "WRENCH_TYPES",
    "JointStream",
    "Recording",
    "TopicInfo",
    "WrenchStream",
]

WRENCH_TYPES = ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/WrenchStamped")
#: an unstamped wrench: its log time is its stamp, its frame is ``--sensor-frame``
UNSTAMPED_WRENCH_TYPES = ("geometry_msgs/msg/Wrench", "geometry_msgs/Wrench")
ANY_WRENCH_TYPES = WRENCH_TYPES + UNSTAMPED_WRENCH_TYPES
#: prefix of the joint columns of messages whose ``name`` array is empty
UNNAMED = "#"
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


def _common(missing: list[str], prefixes: Callable[[str], set[str]]) -> set[str]:
    """The prefixes every one of ``missing`` has (``prefixes(j)``: each joint's own)."""
    out: set[str] | None = None
    for j in missing:
        ps = prefixes(j)
        out = ps if out is None else out & ps
    return out or set()


@dataclass
class JointStream:
    """Samples of a JointState topic, sorted by stamp, over the union of the joint names its
    messages carry (mapping is by name, never by order).

    Attributes
    ----------
    t_ns : ndarray, shape (M,), int64
    names : list of str
        Every joint name any message carries, in order of first appearance.
    position, velocity : ndarray, shape (M, U)
        NaN where a message lacks the joint (or, for velocity, carries no velocities).
    """

    topic: str
    t_ns: NDArray[np.int64]
    names: list[str]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    #: the tick of a clock coarser than the messages, ns, whose runs of equal stamps the
    #: reader spread evenly (0.0: the stamps were distinct)
    coarse_tick_ns: float = 0.0
    #: the topic the velocities were joined from, when not ``topic`` (positions and
    #: velocities recorded apart, :func:`ftlog.io.session.read_session`)
    velocity_topic: str | None = None

    def name_set(self) -> set[str]:
        """Every joint name any message carries."""
        return set(self.names)

    def map_unnamed(self, movable: list[str]) -> str | None:
        """Give the columns of messages without names (``#0``, ``#1``…) the URDF's movable
        joints ``movable``, in order, when their counts match; returns the warning to show.

        Raises
        ------
        ModelError
            When the counts differ: the positions cannot be mapped.
        """
        unnamed = [n for n in self.names if n.startswith(UNNAMED)]
        if not unnamed:
            return None
        if len(unnamed) != len(movable):
            hint = (
                "hold the joints the recording does not carry with --fixed-joint NAME=VALUE"
                if len(unnamed) < len(movable)
                else "give the matching URDF with --urdf"
            )
            raise ModelError(
                f"{self.topic}: messages carry {len(unnamed)} positions and no joint names, "
                f"and the URDF has {len(movable)} movable joints not held by --fixed-joint "
                f"({', '.join(movable)}); they cannot be mapped: {hint}, or record the names"
            )
        order = sorted(unnamed, key=lambda n: int(n[len(UNNAMED) :]))
        target = dict(zip(order, movable, strict=True))
        keep = list(range(len(self.names)))
        for k, n in enumerate(self.names):
            if n not in target:
                continue
            new = target[n]
            if new in self.names:  # named messages carry it too: one column, both sources
                c = self.names.index(new)
                fill = ~np.isfinite(self.position[:, c])
                self.position[fill, c] = self.position[fill, k]
                self.velocity[fill, c] = self.velocity[fill, k]
                keep.remove(k)
            else:
                self.names[k] = new
        if len(keep) < len(self.names):
            self.names = [self.names[k] for k in keep]
            self.position = self.position[:, keep]
            self.velocity = self.velocity[:, keep]
        return (
            f"{self.topic}: {len(unnamed)} joint positions arrive without names; mapped in the "
            f"URDF's movable-joint order ({', '.join(movable)})"
        )

    def map_prefixed(self, movable: list[str], prefix: str | None = None) -> str | None:
        """Give the URDF's movable joints ``movable`` that no message names the columns
        recorded under one prefix (a driver's ``tf_prefix``: ``robot1_shoulder_pan_joint``
        for ``shoulder_pan_joint``), or the URDF's names less one; ``prefix`` (``--joint-
        prefix``) chooses among several (two arms on one topic). Returns the warning to
        show (None: nothing to map).

        Raises
        ------
        ModelError
            When the joints are recorded under several prefixes and none is chosen.
        """
        missing = [j for j in movable if j not in self.names]
        if not missing:
            return None
        target: dict[str, str] = {}  # recorded name -> URDF name
        if prefix is not None:
            target = {prefix + j: j for j in missing if prefix + j in self.names}
            target.update(
                {
                    j[len(prefix) :]: j
                    for j in missing
                    if j.startswith(prefix) and j[len(prefix) :] in self.names
                }
            )
        else:
            longer = _common(
                missing, lambda j: {r[: -len(j)] for r in self.names if r.endswith(j) and r != j}
            )
            shorter = _common(
                missing, lambda j: {j[: -len(r)] for r in self.names if j.endswith(r) and r != j}
            )
            if len(longer) > 1:
                raise ModelError(
                    f"{self.topic}: the URDF's joints are recorded under several prefixes "
                    f"({', '.join(repr(p) for p in sorted(longer))}); choose one with "
                    "--joint-prefix PREFIX"
                )
            if longer:
                (p,) = longer
                target = {p + j: j for j in missing}
            elif len(shorter) == 1:
                (p,) = shorter
                target = {j[len(p) :]: j for j in missing}
        if len(target) != len(missing):
            return None  # the usual error names what is missing
        for k, n in enumerate(self.names):
            if n in target:
                self.names[k] = target[n]
        first = next(iter(target.items()))
        return (
            f"{self.topic}: {len(target)} joints are recorded under other names "
            f"({first[0]} for {first[1]}, …); mapped onto the URDF's"
        )

    def matrices(
        self, joints: list[str]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Position and velocity of ``joints`` per message, by name.

        Returns
        -------
        q, dq : ndarray, shape (M, J)
            NaN where a message lacks the joint (or, for ``dq``, lacks velocities).
        has_velocity : ndarray, shape (M,), bool
            Every one of ``joints`` has a finite velocity in the message.
        """
        missing = [j for j in joints if j not in self.name_set()]
        if missing:
            raise ModelError(
                f"the JointState topic {self.topic} has no state for URDF joints "
                f"{', '.join(missing)}; give the matching URDF with --urdf, or hold them with "
                "--fixed-joint NAME=VALUE"
            )
        cols = [self.names.index(j) for j in joints]
        if cols == list(range(self.position.shape[1])):
            q, dq = self.position, self.velocity  # the model's order already: no copy
        else:  # row-major copies (fancy indexing on columns would give column-major ones)
            q = np.take(self.position, cols, axis=1)
            dq = np.take(self.velocity, cols, axis=1)
        has_v = np.ones(len(dq), bool)
        for c in range(dq.shape[1]):  # a column at a time: a row reduction is several× slower
            has_v &= np.isfinite(dq[:, c])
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
    tf: list[TfEdge] = field(default_factory=list)  # /tf_static, and the start of /tf
    #: how the wrench's frame was found on the robot (set with the model)
    frame_note: str | None = None
    #: which meshes of the robot description are missing here (None: all found)
    mesh_note: str | None = None
    #: continuous joints reported wrapped: the wraps taken out of each (:mod:`ftlog.timeline.wrap`)
    unwrapped: dict[str, int] = field(default_factory=dict)
    #: where the description's meshes came from, a line per package (report.md)
    mesh_sources: list[str] = field(default_factory=list)
    #: what ftlog did with the recording's layout that the user should know but need not
    #: act on (topics joined, what the URDF lacks): printed as notes, never warnings
    notes: list[str] = field(default_factory=list)

    @property
    def start_ns(self) -> int:
        return int(min(self.wrench.t_ns[0], self.joints.t_ns[0]))

    @property
    def end_ns(self) -> int:
        return int(max(self.wrench.t_ns[-1], self.joints.t_ns[-1]))
