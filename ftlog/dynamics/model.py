"""A robot model compiled for batch dynamics around one force/torque sensor.

The URDF tree is cut at the sensor link. Everything the sensor carries (its strict
descendants) becomes a list of rigid *bodies*: body 0 is the group of links rigidly attached
below the sensor (expressed in the sensor frame; for a base sensor, the links between the
sensor and the first moving joint, whose weight is constant), and one body per moving joint
beyond it, each merging the links fixed to that joint's child. The sensor link's own mass is
on the far side of the measuring plane and is not part of the predicted wrench. The chain
from the URDF root down to the sensor gives the sensor's own motion (none for a base sensor).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import Inertial, Pose, Urdf
from ftlog.errors import ModelError

__all__ = ["G0", "Body", "RobotModel", "Step", "build_model"]

#: Standard gravity, m/s².
G0 = 9.80665


@dataclass(frozen=True)
class Step:
    """One moving joint of a kinematic chain.

    ``parent_T_joint`` maps the joint frame (before the joint's own motion) into the frame of
    the step's parent (the previous body); ``axis`` is the unit axis in the joint frame.
    """

    joint: str
    kind: str  # "revolute" or "prismatic" ("continuous" is revolute)
    parent: int  # index of the parent body, -1 for the sensor's upstream root
    parent_T_joint: Pose
    axis: NDArray[np.float64]
    q_index: int


@dataclass(frozen=True)
class Body:
    """A rigid group of links moved by one joint (or fixed below the sensor, body 0).

    Attributes
    ----------
    frame : str
        The link whose frame is the body frame (the sensor link for body 0).
    mass : float
        Total mass, kg.
    com : ndarray, shape (3,)
        Centre of mass in the body frame, m.
    inertia : ndarray, shape (3, 3)
        Inertia about the centre of mass, body axes, kg·m².
    body_T_link : dict of str to Pose
        Every link of the group, placed in the body frame.
    """

    frame: str
    mass: float
    com: NDArray[np.float64]
    inertia: NDArray[np.float64]
    body_T_link: dict[str, Pose] = field(default_factory=dict)


@dataclass(frozen=True)
class RobotModel:
    """The compiled model: what :mod:`ftlog.dynamics.rnea` needs, and names to map data to it.

    Attributes
    ----------
    joint_names : list of str
        The moving joints whose state the model needs, in the column order of ``q``.
    steps : list of Step
        Moving joints beyond the sensor, parents before children; step ``k`` moves body
        ``k + 1``.
    upstream : list of Step
        Moving joints between the URDF root and the sensor (empty for a base sensor);
        their ``parent`` indexes the previous upstream step (-1 = the root).
    upstream_T_sensor : Pose
        Constant transform from the last upstream step's child frame (or the root) to the
        sensor frame.
    gravity_root : ndarray, shape (3,)
        Gravity in the URDF root frame, m/s².
    external : bool
        The wrench is an estimate of the external wrench alone (``--wrench-kind
        external``): the reading predicted with no contact is zero
        (:func:`ftlog.dynamics.rnea.sensor_wrench`).
    """

    urdf: Urdf
    sensor: str
    joint_names: list[str]
    bodies: list[Body]
    steps: list[Step]
    upstream: list[Step]
    upstream_T_sensor: Pose
    gravity_root: NDArray[np.float64]
    external: bool = False

    @property
    def n_joints(self) -> int:
        """Number of joint coordinates (columns of ``q``)."""
        return len(self.joint_names)

    def link_body(self) -> dict[str, tuple[int, Pose]]:
        """For every link the sensor carries: (body index, ``body_T_link``)."""
        out: dict[str, tuple[int, Pose]] = {}
        for i, b in enumerate(self.bodies):
            for ln, pose in b.body_T_link.items():
                out[ln] = (i, pose)
        return out

    def moving_links(self) -> list[str]:
        """Links beyond the first moving joint after the sensor (candidate contact links)."""
        return [ln for i, b in enumerate(self.bodies) if i > 0 for ln in b.body_T_link]


def _merge(parts: list[tuple[Inertial, Pose]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass, centre of mass and inertia about it of rigidly joined inertials."""
    mass = sum(i.mass for i, _ in parts)
    if mass <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    coms = [pose.apply(i.com) for i, pose in parts]
    com = sum(i.mass * c for (i, _), c in zip(parts, coms, strict=True)) / mass
    inertia = np.zeros((3, 3))
    for (i, pose), c in zip(parts, coms, strict=True):
        d = c - com
        r = pose.rotation
        inertia += r @ i.inertia @ r.T + i.mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return float(mass), np.asarray(com, dtype=float), inertia


def _rigid_group(urdf: Urdf, link: str) -> dict[str, Pose]:
    """``link`` and every link reached from it through fixed joints, placed in its frame."""
    group = {link: Pose()}
    stack = [link]
    while stack:
        cur = stack.pop()
        for jn in urdf.child_joints.get(cur, []):
            j = urdf.joints[jn]
            if not j.moving:
                group[j.child] = group[cur].compose(j.parent_T_joint)
                stack.append(j.child)
    return group


def build_model(
    urdf: Urdf,
    sensor: str,
    gravity_root: tuple[float, float, float] = (0.0, 0.0, -G0),
    payload: tuple[float, float, float, float] | None = None,
) -> RobotModel:
    """Compile ``urdf`` for a sensor at link ``sensor``.

    Parameters
    ----------
    urdf : Urdf
    sensor : str
        The link whose frame the wrench is measured in (``header.frame_id``).
    gravity_root : tuple of 3 float
        Gravity in the URDF root frame (default: -9.80665 m/s² along z).
    payload : (mass, cx, cy, cz), optional
        A tool or load rigidly fixed to the sensor that the URDF does not describe: its mass
        (kg) and centre of mass in the sensor frame (m), as a point mass.

    Raises
    ------
    ModelError
        When ``sensor`` is not a link of the URDF.
    """
    if sensor not in urdf.links:
        near = ", ".join(list(urdf.links)[:8])
        raise ModelError(
            f"the URDF has no link {sensor!r} for the sensor frame (links: {near}…); "
            "give the sensor link with --sensor-frame"
        )
    # upstream: moving joints from the root to the sensor
    upstream: list[Step] = []
    acc = Pose()
    joint_names: list[str] = []
    for jn in urdf.ancestors(sensor):
        j = urdf.joints[jn]
        if j.moving:
            upstream.append(
                Step(
                    jn,
                    _kind(j.type),
                    len(upstream) - 1,
                    acc.compose(j.parent_T_joint),
                    j.axis.copy(),
                    len(joint_names),
                )
            )
            joint_names.append(jn)
            acc = Pose()
        else:
            acc = acc.compose(j.parent_T_joint)
    upstream_T_sensor = acc

    # downstream bodies
    bodies: list[Body] = []
    steps: list[Step] = []
    group0 = _rigid_group(urdf, sensor)
    body_of: dict[str, tuple[int, Pose]] = {}

    def add_body(frame: str, group: dict[str, Pose], skip: str | None) -> int:
        parts = [
            (urdf.links[ln].inertial, pose)
            for ln, pose in group.items()
            if ln != skip and urdf.links[ln].inertial is not None
        ]
        mass, com, inertia = _merge(parts)  # type: ignore[arg-type]
        links = {ln: pose for ln, pose in group.items() if ln != skip}
        bodies.append(Body(frame, mass, com, inertia, links))
        for ln, pose in group.items():
            body_of[ln] = (len(bodies) - 1, pose)
        return len(bodies) - 1

    add_body(sensor, group0, skip=sensor)
    if payload is not None:
        mass, cx, cy, cz = payload
        if not mass > 0:
            raise ModelError(f"the payload mass must be positive, got {mass}")
        b0 = bodies[0]
        parts = [(Inertial(b0.mass, b0.com, b0.inertia), Pose())] if b0.mass > 0 else []
        parts.append(
            (Inertial(float(mass), np.array([cx, cy, cz], float), np.zeros((3, 3))), Pose())
        )
        m0, c0, i0 = _merge(parts)
        bodies[0] = Body(b0.frame, m0, c0, i0, b0.body_T_link)
    queue = [sensor]
    while queue:
        link = queue.pop(0)
        b_idx, b_T_link = body_of[link]
        for jn in urdf.child_joints.get(link, []):
            j = urdf.joints[jn]
            if not j.moving:
                queue.append(j.child)
                continue
            steps.append(
                Step(
                    jn,
                    _kind(j.type),
                    b_idx,
                    b_T_link.compose(j.parent_T_joint),
                    j.axis.copy(),
                    len(joint_names),
                )
            )
            joint_names.append(jn)
            add_body(j.child, _rigid_group(urdf, j.child), skip=None)
            queue.append(j.child)
    return RobotModel(
        urdf,
        sensor,
        joint_names,
        bodies,
        steps,
        upstream,
        upstream_T_sensor,
        np.asarray(gravity_root, dtype=float),
    )


def _kind(jtype: str) -> str:
    return "prismatic" if jtype == "prismatic" else "revolute"
