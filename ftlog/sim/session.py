"""Simulate a recorded session: exact physics from Pinocchio, a realistic sensor, ROS 2 MCAP.

The wrench is Pinocchio's RNEA with the contact force as an external force, evaluated at
every (jittered) sample instant; ftlog's own dynamics are never used here, so a session is
an independent check of the analysis. The generating robot may differ from the URDF written
into the recording (``mass_error``, ``com_error_m``), as a real robot differs from its CAD.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import parse_urdf
from ftlog.errors import SimulationError
from ftlog.sim.layout import Streams, write_recording
from ftlog.sim.motion import ContactSpec, Trajectory

__all__ = ["T0_NS", "Physics", "SensorNoise", "SessionSpec", "as_revolute", "simulate"]

F64 = NDArray[np.float64]

from ftlog.metrics.score import GROUND_TRUTH_METADATA  # noqa: E402

T0_NS = 1_765_000_000_000_000_000  # the recording's first instant (a 2025 epoch time)


@dataclass
class SensorNoise:
    """The sensor and encoder model (SI units)."""

    force_sigma_n: float = 0.2
    moment_sigma_nm: float = 0.01
    bias: tuple[float, ...] = (2.4, -1.7, 3.1, 0.12, -0.08, 0.05)
    drift_per_s: tuple[float, ...] = (0.01, -0.006, 0.012, 5e-4, -3e-4, 2e-4)
    encoder_bits: int = 20  # quantization: one revolution / 2**bits
    velocity_sigma: float = 2e-3
    stamp_jitter_s: float = 50e-6


@dataclass
class SessionSpec:
    """Everything that defines a simulated session."""

    name: str
    urdf_text: str
    sensor_frame: str
    trajectory: Trajectory
    contacts: list[ContactSpec] = field(default_factory=list)
    wrench_hz: float = 1000.0
    joint_hz: float = 500.0
    noise: SensorNoise = field(default_factory=SensorNoise)
    mass_error: float = 0.0  # relative std of each link's mass in the generating robot
    com_error_m: float = 0.0  # std of each centre-of-mass coordinate, m
    seed: int = 0
    robot_seed: int = 0  # draws the model error: one generating robot per value
    wrench_topic: str = "/ft_sensor/wrench"
    joints_topic: str = "/joint_states"
    joint_noise_rad: float = 0.0  # white noise on the recorded joint positions (σ, rad or m)
    joint_velocities: bool = True  # False: JointState carries positions only
    clock_offset_s: float = 0.0  # the joints' clock runs this far ahead of the wrench's
    #: the controller's own update rate, Hz, when its driver publishes faster: each JointState
    #: carries the latest update (sample and hold), so updates are republished unchanged
    joint_update_hz: float | None = None
    #: the joint states stamped on arrival: the controller samples on a regular clock and each
    #: stamp is late by an exponential delay of this mean, s (in order; 0: stamped when sampled)
    joint_stamp_delay_s: float = 0.0
    recorded_urdf: str | None = None  # the description written (default: urdf_text)
    layout: str = "plain"  # how the recording is laid out (ftlog.sim.layout.LAYOUTS)
    #: ``measured``: the sensor's reading; ``external``: an arm's estimate of the external
    #: wrench alone (the contacts' wrench, with the sensor's bias and noise)
    wrench_kind: str = "measured"
    #: joints the trajectory holds still and a driver does not publish (a gripper's
    #: fingers beside Franka's arm state), name to value
    held_joints: dict[str, float] = field(default_factory=dict)
    #: the tool the sensor carries in truth, for the ground truth: mass (kg) and centre of
    #: mass (m, sensor frame), when the recorded URDF gives it otherwise
    tool: tuple[float, tuple[float, float, float]] | None = None


def _pin() -> Any:
    try:
        import pinocchio
    except ImportError:
        raise SimulationError("the simulator needs Pinocchio: pip install 'ftlog[sim]'") from None
    return pinocchio


def _stamps(duration_s: float, hz: float, jitter_s: float, rng: np.random.Generator) -> F64:
    n = round(duration_s * hz)
    t = np.arange(n) / hz + rng.normal(0.0, jitter_s, n)
    t = np.clip(t, 0.0, duration_s)
    return np.sort(t)


def as_revolute(text: str, joint: str) -> str:
    """The URDF with fixed joint ``joint`` made revolute (held at zero by the simulator):
    Pinocchio then reports the wrench transmitted through it."""
    pat = re.compile(rf'<joint name="{re.escape(joint)}" type="fixed">(.*?)</joint>', re.S)
    found = pat.search(text)
    if found is None:
        raise SimulationError(f"the URDF has no fixed joint {joint!r} below the sensor")
    return pat.sub(
        f'<joint name="{joint}" type="revolute">{found.group(1)}<axis xyz="0 0 1"/>'
        '<limit lower="-3.14" upper="3.14" effort="1" velocity="1"/></joint>',
        text,
    )


class Physics:
    """Pinocchio model of the generating robot.

    A sensor at the URDF root is the root of a free-flyer model (its first six torques are
    the base wrench). A sensor elsewhere measures what its one fixed child joint transmits:
    that joint is made revolute and held at zero, and ``data.f`` of it is the wrench.

    Parameters
    ----------
    spec : SessionSpec
        Its URDF and sensor frame; ``mass_error`` and ``com_error_m`` perturb the bodies,
        the same for every session of one ``robot_seed``.
    rng : numpy.random.Generator
        Not drawn from (the bodies' errors come from ``robot_seed`` alone).
    """

    def __init__(self, spec: SessionSpec, rng: np.random.Generator) -> None:
        pin = self.pin = _pin()
        urdf = parse_urdf(spec.urdf_text)
        self.sensor = spec.sensor_frame
        self.at_root = urdf.root == spec.sensor_frame
        if self.at_root:
            self.model = pin.buildModelFromXML(spec.urdf_text, pin.JointModelFreeFlyer())
        else:
            kids = urdf.child_joints.get(spec.sensor_frame, [])
            if len(kids) != 1 or urdf.joints[kids[0]].moving:
                raise SimulationError(
                    "the simulator needs a sensor link with one fixed child "
                    "joint (or the URDF root)"
                )
            self.model = pin.buildModelFromXML(as_revolute(spec.urdf_text, kids[0]))
            self.jid = self.model.getJointId(kids[0])
            self.sensor_M_joint = (
                self.model.frames[self.model.getFrameId(spec.sensor_frame)].placement.inverse()
                * self.model.jointPlacements[self.jid]
            )
        self.model.gravity.linear = np.array([0.0, 0.0, -9.80665])
        if spec.mass_error or spec.com_error_m:
            # the robot's own generator: every session of one robot_seed has the same robot
            robot_rng = np.random.default_rng([spec.robot_seed, 0x0B07])
            for i in range(1, self.model.njoints):
                ins = self.model.inertias[i]
                if ins.mass <= 0:
                    continue
                scale = max(0.5, 1.0 + robot_rng.normal(0.0, spec.mass_error))
                lever = ins.lever + robot_rng.normal(0.0, spec.com_error_m, 3)
                self.model.inertias[i] = pin.Inertia(ins.mass * scale, lever, ins.inertia * scale)
        self.data = self.model.createData()

    def moving_params(self) -> dict[str, list[float]]:
        """The generating robot's inertial parameters per moving joint (Pinocchio's dynamic
        parameters: mass, first moment, inertia about the joint frame = the child link's)."""
        m = self.model
        return {
            m.names[i]: [float(x) for x in m.inertias[i].toDynamicParameters()]
            for i in range(1, m.njoints)
            if m.joints[i].nq == 1  # not the free flyer
        }

    def joint_index(self, names: list[str]) -> tuple[list[int], list[int]]:
        """Where the joints ``names`` are in Pinocchio's configuration and velocity
        vectors: (q indexes, v indexes)."""
        m = self.model
        missing = [n for n in names if not m.existJointName(n)]
        if missing:
            raise SimulationError(f"the URDF has no joints {missing}")
        ids = [m.getJointId(n) for n in names]
        return [m.joints[i].idx_q for i in ids], [m.joints[i].idx_v for i in ids]

    def configure(self, names: list[str], qq: F64, q: F64) -> None:
        """Put the joint angles ``q`` (J,) into Pinocchio's configuration ``qq``: a
        continuous joint is an unbounded revolute there, two numbers (cos θ, sin θ)."""
        m = self.model
        for name, x in zip(names, q, strict=True):
            jm = m.joints[m.getJointId(name)]
            if jm.nq == 2:
                qq[jm.idx_q], qq[jm.idx_q + 1] = np.cos(x), np.sin(x)
            else:
                qq[jm.idx_q] = x

    def wrench(
        self, names: list[str], q: F64, dq: F64, ddq: F64, forces: list[tuple[str, F64, F64]]
    ) -> F64:
        """Sensor reading per frame, (N, 6); ``forces`` = (link, p_link (3,) or per frame
        (N, 3), f (N, 3))."""
        pin, m, d = self.pin, self.model, self.data
        _, iv = self.joint_index(names)
        frames = [(m.frames[m.getFrameId(ln)], p, f) for ln, p, f in forces]
        out = np.empty((len(q), 6))
        qq = pin.neutral(m)
        vv = np.zeros(m.nv)
        aa = np.zeros(m.nv)
        for k in range(len(q)):
            self.configure(names, qq, q[k])
            vv[iv], aa[iv] = dq[k], ddq[k]
            fext = [pin.Force.Zero() for _ in range(m.njoints)]
            if any(np.any(f[k]) for _, _, f in frames):
                pin.forwardKinematics(m, d, qq)
                for fr, p_link, f in frames:
                    if not np.any(f[k]):
                        continue
                    o_joint = d.oMi[fr.parentJoint]
                    p_joint = fr.placement.act(p_link if p_link.ndim == 1 else p_link[k])
                    f_joint = o_joint.rotation.T @ f[k]
                    fext[fr.parentJoint] += pin.Force(f_joint, np.cross(p_joint, f_joint))
            tau = pin.rnea(m, d, qq, vv, aa, fext)
            if self.at_root:
                out[k] = -tau[:6]
            else:
                f = self.sensor_M_joint.act(d.f[self.jid])
                out[k, :3], out[k, 3:] = -f.linear, -f.angular
        return out

    def link_pose(self, names: list[str], q: F64, link: str, frame: str = "") -> tuple[F64, F64]:
        """``frame_T_link`` (rotation, translation) at ``q``; ``frame`` defaults to the world
        (the URDF root), ``"sensor"`` is the sensor frame."""
        pin, m, d = self.pin, self.model, self.data
        qq = pin.neutral(m)
        self.configure(names, qq, q)
        pin.framesForwardKinematics(m, d, qq)
        o = d.oMf[m.getFrameId(link)]
        if frame == "sensor" and not self.at_root:
            o = d.oMf[m.getFrameId(self.sensor)].inverse() * o
        return np.array(o.rotation), np.array(o.translation)


def simulate(spec: SessionSpec, joint_names: list[str], out: Path) -> dict[str, Any]:
    """Simulate ``spec`` and write a ROS 2 MCAP session to ``out`` (atomically).

    Returns the ground truth that is also stored in the file's metadata record
    ``ftlog.ground_truth`` (see ``schemas/ground_truth.json``).
    """
    try:
        import mcap_ros2.writer  # noqa: F401
    except ImportError:
        raise SimulationError(
            "the simulator needs mcap-ros2-support: pip install 'ftlog[sim]'"
        ) from None
    rng = np.random.default_rng(spec.seed)
    phys = Physics(spec, rng)
    nz = spec.noise
    dur = spec.trajectory.duration_s
    t_w = _stamps(dur, spec.wrench_hz, nz.stamp_jitter_s, rng)
    regular = spec.joint_stamp_delay_s > 0  # a controller's own clock: no jitter
    t_j = _stamps(dur, spec.joint_hz, 0.0 if regular else nz.stamp_jitter_s, rng)

    q, dq, ddq = spec.trajectory.state(t_w)
    forces = [
        (c.link, c.p_link if c.slide is None else c.points(t_w), c.force(t_w))
        for c in spec.contacts
    ]
    wrench = phys.wrench(joint_names, q, dq, ddq, forces)
    if spec.wrench_kind == "external":  # the contacts' wrench alone
        touched = np.zeros(len(t_w), bool)
        for _, _, f in forces:
            touched |= np.any(f != 0.0, axis=1)
        free = phys.wrench(joint_names, q[touched], dq[touched], ddq[touched], [])
        external = np.zeros_like(wrench)
        external[touched] = wrench[touched] - free
        wrench = external
    elif spec.wrench_kind != "measured":
        raise SimulationError(f"unknown wrench kind {spec.wrench_kind!r}: measured or external")
    bias = np.asarray(nz.bias) + np.outer(t_w, nz.drift_per_s)
    sig = np.array([nz.force_sigma_n] * 3 + [nz.moment_sigma_nm] * 3)
    measured = wrench + bias + rng.normal(0.0, 1.0, wrench.shape) * sig

    # the controller's samples: at the messages' stamps, or at its own updates (republished)
    t_s = t_j if spec.joint_update_hz is None else _stamps(dur, spec.joint_update_hz, 0.0, rng)
    qj, dqj, _ = spec.trajectory.state(t_s)
    step = 2 * math.pi / 2**nz.encoder_bits
    if spec.joint_noise_rad:
        qj = qj + rng.normal(0.0, spec.joint_noise_rad, qj.shape)
    qj_meas = np.round(qj / step) * step
    dqj_meas = dqj + rng.normal(0.0, nz.velocity_sigma, dqj.shape)
    if spec.joint_update_hz is not None:  # each message: the latest update at its stamp
        held = np.maximum(np.searchsorted(t_s, t_j, side="right") - 1, 0)
        qj_meas, dqj_meas = qj_meas[held], dqj_meas[held]

    truth: dict[str, Any] = {
        "version": 1,
        "scenario": spec.name,
        "sensor_frame": spec.sensor_frame,
        "t0_ns": T0_NS,
        "duration_s": dur,
        "noise": asdict(nz),
        "mass_error": spec.mass_error,
        "com_error_m": spec.com_error_m,
        "seed": spec.seed,
        "wrench_hz": spec.wrench_hz,
        "joint_hz": spec.joint_hz,
        "joint_noise_rad": spec.joint_noise_rad,
        "joint_velocities": spec.joint_velocities,
        "clock_offset_s": spec.clock_offset_s,
        "joint_update_hz": spec.joint_update_hz,
        "joint_stamp_delay_s": spec.joint_stamp_delay_s,
        "layout": spec.layout,
        "wrench_kind": spec.wrench_kind,
        "contacts": [],
    }
    if spec.tool is not None:
        truth["tool"] = {"mass_kg": spec.tool[0], "com_sensor_m": list(spec.tool[1])}
    if spec.mass_error or spec.com_error_m:
        truth["robot_seed"] = spec.robot_seed
        truth["robot_params"] = phys.moving_params()
    for i, c in enumerate(spec.contacts):
        tp = c.t_peak_s
        qp, _, _ = spec.trajectory.state(np.array([tp]))
        r, p = phys.link_pose(joint_names, qp[0], c.link, "sensor")
        r_s, _ = phys.link_pose(joint_names, qp[0], spec.sensor_frame)
        f_peak = r_s.T @ c.force(np.array([tp]))[0]  # the force in the sensor frame
        truth["contacts"].append(
            {
                "id": i,
                "link": c.link,
                "t_start_ns": T0_NS + round(c.t_start_s * 1e9),
                "t_end_ns": T0_NS + round((c.t_start_s + c.duration_s) * 1e9),
                "t_peak_ns": T0_NS + round(tp * 1e9),
                "p_link_m": [float(x) for x in c.p_link],
                "p_sensor_m": [float(x) for x in r @ c.p_link + p],
                "f_peak_n": [float(x) for x in f_peak],
                "peak_force_n": float(np.linalg.norm(f_peak)),
                "turn_deg": math.degrees(c.turn_rad),
            }
        )
        if c.slide is not None:  # the path, link frame: from the start to the end
            truth["contacts"][-1]["slide_link_m"] = [float(x) for x in c.slide]

    w_ns = T0_NS + np.round(t_w * 1e9).astype(np.int64)
    # the joint states are stamped by their own clock, which runs clock_offset_s ahead
    j_ns = T0_NS + np.round((t_j + spec.clock_offset_s) * 1e9).astype(np.int64)
    if regular:  # stamped on arrival, each message after the one before
        late = np.round(rng.exponential(spec.joint_stamp_delay_s * 1e9, len(j_ns)))
        ramp = np.arange(len(j_ns), dtype=np.int64) * 1000  # 1 µs apart at least
        j_ns = np.maximum.accumulate(j_ns + late.astype(np.int64) - ramp) + ramp
    streams = Streams(
        spec.sensor_frame,
        list(joint_names),
        w_ns,
        measured,
        j_ns,
        qj_meas,
        dqj_meas if spec.joint_velocities else None,
        spec.recorded_urdf or spec.urdf_text,
        T0_NS,
        {GROUND_TRUTH_METADATA: {"json": json.dumps(truth)}},
        held=tuple(spec.held_joints),
    )
    write_recording(out, streams, spec.layout, spec.wrench_topic, spec.joints_topic)
    return truth
