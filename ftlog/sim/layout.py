"""How a simulated session is laid out in its recording: the ways real robots publish.

The same simulated data (one seed, one session) can be written plainly — one JointState
publisher with the URDF's joints in order, one WrenchStamped in the URDF's sensor link —
or as real recordings come: arm joints from two drivers on one topic and a gripper from a
third, names in another order, extra joints, messages without names, the wrench in a
sensor driver's frame known only through ``/tf_static``, unstamped ``geometry_msgs/Wrench``,
a second (filtered) wrench topic, joints and wrench recorded into separate files, the
first and last joints declared ``continuous`` and reported modulo a turn (as Kinova's driver
reports them), joint names under a driver's ``tf_prefix``, frame ids with ROS 1's leading
slash (``/ft_sensor``), velocities published as zeros (``joint_state_publisher`` aggregating
a source without them; its twin is the session without velocities), a sensor that reports
the reaction (every sign reversed) or its moments in N·mm, ``joint_state_publisher`` started
beside the driver (its zeros for the same joints at 10 Hz between the driver's messages, or
after every one of them), a sensor mounted turned by 30° about its z axis against the URDF's
frame, or as Franka's state controller records an arm (``franka-state``: the arm's
positions and velocities on two JointState topics without names and stamped 0, its fingers
not published, the estimated external wrench ``F_ext`` in ``panda_K``, a frame neither the
URDF nor TF knows).
Every layout carries exactly the plain session's samples (up to whole turns; the last four
with what a driver or a launch file adds), so the analysis of each must give its twin's
events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import rpy_to_matrix
from ftlog.errors import SimulationError
from ftlog.export.atomic import atomic_path

F64 = NDArray[np.float64]

LAYOUTS = (
    "plain",
    "split-publishers",
    "shuffled-names",
    "extra-joints",
    "empty-names",
    "tf-frame",
    "unstamped-wrench",
    "two-wrench-topics",
    "split-files",
    "wrapped-continuous",
    "prefixed-names",
    "slashed-frames",
    "zero-velocities",
    "reaction-wrench",
    "moments-in-nmm",
    "joint-state-publisher",
    "joint-state-publisher-fast",
    "turned-sensor",
    "franka-state",
)
#: the ``franka-state`` layout's topics and its wrench frame, ``panda_K`` at Franka's
#: default end effector: 0.1034 m along the flange's z, turned -45° about it
FRANKA_POSITIONS = "/franka_state_controller/joint_position"
FRANKA_VELOCITIES = "/franka_state_controller/joint_velocity"
FRANKA_WRENCH = "/franka_state_controller/F_ext"
FRANKA_FRAME = "panda_K"
FRANKA_K_XYZ = (0.0, 0.0, 0.1034)
FRANKA_K_RPY = (0.0, 0.0, -math.pi / 4)
#: the driver frame of the ``tf-frame`` layout: a non-trivial fixed transform from the
#: URDF's sensor link (xyz, rpy)
TF_FRAME = "ft_sensor_driver"
TF_XYZ = (0.012, -0.007, 0.031)
TF_RPY = (0.3, -0.2, 1.1)
GRIPPER_JOINT = "gripper_finger_joint"
#: the ``prefixed-names`` layout's joint-name prefix (a driver's ``tf_prefix``)
PREFIX = "robot1_"
TRANSPORT_NS = 300_000  # log time = stamp + 0.3 ms
TURN_DEG = 30.0  # the ``turned-sensor`` layout's turn about the sensor's z axis


@dataclass
class Streams:
    """What the recording carries, on the simulation's clocks.

    Attributes
    ----------
    w_ns : (N,) int64, wrench stamps; wrench : (N, 6), in the sensor link's frame
    j_ns : (M,) int64, joint stamps; q, dq : (M, J); dq None: no velocities recorded
    """

    sensor_frame: str
    joint_names: list[str]
    w_ns: NDArray[np.int64]
    wrench: F64
    j_ns: NDArray[np.int64]
    q: F64
    dq: F64 | None
    urdf_text: str
    t0_ns: int
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    #: joints held still that a driver does not publish (``franka-state``: the fingers)
    held: tuple[str, ...] = ()


def driver_T_link() -> tuple[F64, F64]:
    """The ``tf-frame`` layout's ``link_T_driver`` rotation and translation."""
    return rpy_to_matrix(*TF_RPY), np.asarray(TF_XYZ, dtype=float)


def _in_driver_frame(wrench: F64, link_T_frame: tuple[F64, F64] | None = None) -> F64:
    """A wrench (N, 6) in the sensor link's frame expressed in the driver frame (or in
    the frame ``link_T_frame``, (rotation, translation), places in the link)."""
    r, p = link_T_frame or driver_T_link()  # link_T_driver: x_link = r x_driver + p
    f_l, m_l = wrench[:, :3], wrench[:, 3:]
    f_d = f_l @ r  # r.T @ f for each row
    m_d = (m_l - np.cross(p, f_l)) @ r
    return np.hstack([f_d, m_d])


def _ros_time(t_ns: int) -> dict[str, int]:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def _quat(rpy: tuple[float, float, float]) -> dict[str, float]:
    cr, sr = math.cos(rpy[0] / 2), math.sin(rpy[0] / 2)
    cp, sp = math.cos(rpy[1] / 2), math.sin(rpy[1] / 2)
    cy, sy = math.cos(rpy[2] / 2), math.sin(rpy[2] / 2)
    return {
        "x": sr * cp * cy - cr * sp * sy,
        "y": cr * sp * cy + sr * cp * sy,
        "z": cr * cp * sy - sr * sp * cy,
        "w": cr * cp * cy + sr * sp * sy,
    }


class _Out:
    """One MCAP file being written (mcap-ros2-support's writer, rosbags' message defs)."""

    #: registered up front, in this order (the plain layout's bytes stay as they were);
    #: other types when first written
    TYPES = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped", "std_msgs/msg/String")

    def __init__(self, fh: Any) -> None:
        from mcap.writer import CompressionType
        from mcap_ros2.writer import Writer
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.w = Writer(fh, compression=CompressionType.ZSTD)
        self.sch: dict[str, Any] = {}
        for n in self.TYPES:
            self._schema(n)
        self.queue: list[tuple[int, int, str, str, dict[str, Any]]] = []

    def _schema(self, name: str) -> Any:
        if name not in self.sch:
            text = self.ts.generate_msgdef(name, ros_version=2)[0]
            self.sch[name] = self.w.register_msgdef(name, text)
        return self.sch[name]

    def add(self, log_ns: int, topic: str, msgtype: str, msg: dict[str, Any]) -> None:
        self.queue.append((log_ns, len(self.queue), topic, msgtype, msg))

    def finish(self, metadata: dict[str, dict[str, str]]) -> None:
        self.queue.sort(key=lambda e: (e[0], e[1]))
        for seq, (log_ns, _, topic, msgtype, msg) in enumerate(self.queue):
            self.w.write_message(
                topic,
                self._schema(msgtype),
                msg,
                log_time=log_ns,
                publish_time=log_ns,
                sequence=seq,
            )
        for name, rec in metadata.items():
            self.w.add_metadata(name, rec)
        self.w.finish()  # type: ignore[no-untyped-call]


def _wrench_msg(stamp: int, frame: str, m: F64) -> dict[str, Any]:
    return {
        "header": {"stamp": _ros_time(stamp), "frame_id": frame},
        "wrench": {
            "force": {"x": m[0], "y": m[1], "z": m[2]},
            "torque": {"x": m[3], "y": m[4], "z": m[5]},
        },
    }


def _joint_msg(stamp: int, names: list[str], q: list[float], dq: list[float]) -> dict[str, Any]:
    return {
        "header": {"stamp": _ros_time(stamp), "frame_id": ""},
        "name": names,
        "position": q,
        "velocity": dq,
        "effort": [],
    }


def _franka_joints(out: _Out, s: Streams) -> None:
    """The arm's positions and velocities on two topics, no names, stamped 0 (the log time
    is the only clock), the held joints (fingers) left out."""
    arm = [i for i, n in enumerate(s.joint_names) if n not in s.held]
    for k, t in enumerate(s.j_ns):
        log = int(t) + TRANSPORT_NS
        q = [float(s.q[k, i]) for i in arm]
        dq = [] if s.dq is None else [float(s.dq[k, i]) for i in arm]
        msg = _joint_msg(0, [], q, [])
        out.add(log, FRANKA_POSITIONS, "sensor_msgs/msg/JointState", msg)
        if dq:
            msg = _joint_msg(0, [], [], dq)
            out.add(log + 20_000, FRANKA_VELOCITIES, "sensor_msgs/msg/JointState", msg)


def _add_joints(out: _Out, s: Streams, layout: str, topic: str) -> None:
    if layout == "franka-state":
        _franka_joints(out, s)
        return
    names = list(s.joint_names)
    n = len(names)
    perm = list(range(n))
    if layout in ("shuffled-names", "split-publishers"):
        perm = perm[::-1]  # another order than the URDF's
    groups = [perm]
    if layout == "split-publishers":  # two arm drivers with disjoint joints, same instants
        groups = [perm[: n // 2], perm[n // 2 :]]
    for k, t in enumerate(s.j_ns):
        log = int(t) + TRANSPORT_NS
        for g in groups:
            q = [float(s.q[k, i]) for i in g]
            dq = [] if s.dq is None else [float(s.dq[k, i]) for i in g]
            nm = [names[i] for i in g]
            if layout == "extra-joints":
                nm, q = [*nm, GRIPPER_JOINT, "conveyor_joint"], [*q, 0.01, 3.0]
                dq = [] if s.dq is None else [*dq, 0.0, 0.1]
            if layout == "empty-names":
                nm = []
            if layout == "prefixed-names":  # a driver's tf_prefix, the URDF without it
                nm = [PREFIX + x for x in nm]
            if layout == "zero-velocities":  # filled, but not with the joints' velocities
                dq = [0.0] * len(q)
            out.add(log, topic, "sensor_msgs/msg/JointState", _joint_msg(int(t), nm, q, dq))
        if layout.startswith("joint-state-publisher") and k + 1 < len(s.j_ns):  # its defaults
            mid = (int(t) + int(s.j_ns[k + 1])) // 2
            tick = 100_000_000 if layout == "joint-state-publisher" else 1  # 10 Hz, or always
            if (mid - s.t0_ns) // tick != (int(t) - s.t0_ns) // tick:
                out.add(
                    mid + TRANSPORT_NS,
                    topic,
                    "sensor_msgs/msg/JointState",
                    _joint_msg(mid, names, [0.0] * n, []),
                )
        if layout == "split-publishers" and k % 10 == 0:  # the gripper's driver, slower
            out.add(
                log + 1000,
                topic,
                "sensor_msgs/msg/JointState",
                _joint_msg(int(t), [GRIPPER_JOINT], [0.02], [0.0]),
            )


def _add_wrench(out: _Out, s: Streams, layout: str, topic: str) -> None:
    frame = s.sensor_frame
    wrench = s.wrench
    if layout == "slashed-frames":  # as ROS 1 drivers wrote them before tf2
        frame = "/" + frame
    if layout == "reaction-wrench":  # the sensor's wrench on the robot
        wrench = -wrench
    if layout == "moments-in-nmm":
        wrench = wrench * np.array([1.0, 1.0, 1.0, 1e3, 1e3, 1e3])
    if layout == "turned-sensor":  # its axes turned 30° about z against the URDF's frame
        turn = rpy_to_matrix(0.0, 0.0, math.radians(TURN_DEG))
        wrench = np.hstack((wrench[:, :3] @ turn.T, wrench[:, 3:] @ turn.T))
    if layout == "franka-state":  # in panda_K, which neither the URDF nor TF knows
        frame, topic = FRANKA_FRAME, FRANKA_WRENCH
        k_pose = (rpy_to_matrix(*FRANKA_K_RPY), np.asarray(FRANKA_K_XYZ, dtype=float))
        wrench = _in_driver_frame(s.wrench, k_pose)
    if layout == "tf-frame":
        frame, wrench = TF_FRAME, _in_driver_frame(s.wrench)
        r = {"translation": dict(zip("xyz", TF_XYZ, strict=True)), "rotation": _quat(TF_RPY)}
        out.add(
            s.t0_ns,
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            {
                "transforms": [
                    {
                        "header": {"stamp": _ros_time(s.t0_ns), "frame_id": s.sensor_frame},
                        "child_frame_id": TF_FRAME,
                        "transform": r,
                    }
                ]
            },
        )
    for k, t in enumerate(s.w_ns):
        m = wrench[k]
        if layout == "unstamped-wrench":  # no header: the log time is the only stamp
            out.add(
                int(t),
                topic,
                "geometry_msgs/msg/Wrench",
                {
                    "force": {"x": m[0], "y": m[1], "z": m[2]},
                    "torque": {"x": m[3], "y": m[4], "z": m[5]},
                },
            )
            continue
        out.add(
            int(t) + TRANSPORT_NS,
            topic,
            "geometry_msgs/msg/WrenchStamped",
            _wrench_msg(t, frame, m),
        )
        if layout == "two-wrench-topics":  # a driver's low-passed copy beside the raw one
            lo = max(0, k - 4)
            out.add(
                int(t) + TRANSPORT_NS + 1000,
                topic + "_filtered",
                "geometry_msgs/msg/WrenchStamped",
                _wrench_msg(t, frame, wrench[lo : k + 1].mean(axis=0)),
            )


def _wrapped(s: Streams) -> Streams:
    """The first and last joints made ``continuous`` in the description, their positions
    reported modulo a turn from their median (so the motion passes the wrap, both ways)."""
    q = s.q.copy()
    text = s.urdf_text
    for c in (0, len(s.joint_names) - 1):
        name = s.joint_names[c]
        text = text.replace(
            f'<joint name="{name}" type="revolute">', f'<joint name="{name}" type="continuous">'
        )
        w = float(np.median(q[:, c]))
        q[:, c] = w + np.mod(q[:, c] - w, 2 * math.pi)
    return replace(s, q=q, urdf_text=text)


def write_recording(
    out: Path,
    s: Streams,
    layout: str = "plain",
    wrench_topic: str = "/ft_sensor/wrench",
    joints_topic: str = "/joint_states",
) -> list[Path]:
    """Write ``s`` to ``out`` as ``layout`` lays it out (atomically); returns the files
    written (``split-files``: ``out`` is a folder holding ``wrench.mcap`` and
    ``joints.mcap``)."""
    if layout not in LAYOUTS:
        raise SimulationError(f"unknown layout {layout!r}; choose from {', '.join(LAYOUTS)}")
    if layout == "wrapped-continuous":
        s = _wrapped(s)
    files = [out]
    if layout == "split-files":
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "wrench.mcap", out / "joints.mcap"]
    outs = []
    for path in files:
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            o = _Out(fh)
            first = path == files[0]
            if first:
                o.add(s.t0_ns, "/robot_description", "std_msgs/msg/String", {"data": s.urdf_text})
                _add_wrench(o, s, layout, wrench_topic)
            if not first or len(files) == 1:
                _add_joints(o, s, layout, joints_topic)
            o.finish(s.metadata if first else {})
        outs.append(path)
    return outs
