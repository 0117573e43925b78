"""Named simulated sessions (``ftlog simulate NAME``)."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ftlog.dynamics.urdf import parse_urdf
from ftlog.dynamics.xacro_run import is_xacro
from ftlog.errors import SimulationError
from ftlog.sim.motion import ContactSpec, PtpTrajectory, SineTrajectory, Trajectory, ptp_moves
from ftlog.sim.session import Physics, SessionSpec, simulate

__all__ = [
    "MOTIONS",
    "PAPER_SCENARIOS",
    "PROBE_COM_SENSOR_M",
    "SCENARIOS",
    "UR5_CONTACT_LINKS",
    "UR5_JOINTS",
    "any_robot",
    "bundled_urdf",
    "free_6dof",
    "hand_guided",
    "light_push",
    "moving_6dof",
    "random_perpendicular",
    "run_scenario",
    "sliding",
    "tool_translate",
    "unit_vector",
    "with_probe_length",
    "wrist_probe",
]

UR5_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
UR5_CONTACT_LINKS = [
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_2_link",
]


def bundled_urdf(name: str) -> str:
    """Text of a robot model shipped in ``ftlog/data``."""
    return resources.files("ftlog").joinpath("data", name).read_text(encoding="utf-8")


def unit_vector(v: np.ndarray) -> np.ndarray:
    """``v`` (3,) scaled to length 1 (in the same frame)."""
    out: np.ndarray = v / np.linalg.norm(v)
    return out


def random_perpendicular(v: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random unit vector (3,) perpendicular to the unit vector ``v`` (3,), same frame: a
    contact's turning axis."""
    r = rng.normal(size=3)
    return unit_vector(r - (r @ v) * v)


def _push(
    link: str,
    p_link: np.ndarray,
    t0: float,
    dur: float,
    world_R_link: np.ndarray,
    off_dir: np.ndarray,
    peak: tuple[float, float],
    rng: np.random.Generator,
) -> ContactSpec:
    """A contact at ``p_link`` pushing into the link (against the outward ``off_dir``, link
    frame) with a random sideways part, turning 8–30° about a random perpendicular axis."""
    inward = -(world_R_link @ off_dir)
    d0 = unit_vector(inward + 0.6 * random_perpendicular(inward, rng))
    return ContactSpec(
        link,
        p_link,
        t0,
        dur,
        rng.uniform(*peak),
        d0,
        random_perpendicular(d0, rng),
        math.radians(rng.uniform(8.0, 30.0)),
    )


MOTIONS = ("sine", "continuous", "still", "late", "ptp")


def _ur5_trajectory(
    duration_s: float, rng: np.random.Generator, motion: str = "sine"
) -> Trajectory:
    """Sums of sines with a rest at both ends (``sine``), after a rest at the start only
    (``continuous``: the motion never stops), none at all (``still``: the robot rests), or
    after resting for the session's first third (``late``: a shift whose robot starts
    idle)."""
    _check_motion(motion)
    q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
    return _sines(q0, rng.uniform(0.25, 0.5, (6, 2)), duration_s, rng, motion)


def _check_motion(motion: str) -> None:
    if motion not in MOTIONS:
        raise SimulationError(f"unknown motion {motion!r}; choose from {', '.join(MOTIONS)}")


def _sines(
    q0: np.ndarray, amp: np.ndarray, duration_s: float, rng: np.random.Generator, motion: str
) -> Trajectory:
    """Two sines a joint about ``q0`` (J,) of amplitudes ``amp`` (J, 2), their frequencies
    and phases drawn, with the rests ``motion`` says."""
    if motion == "ptp":
        return ptp_moves(q0, amp.sum(axis=1), duration_s, rng)
    freq = rng.uniform(0.08, 0.25, amp.shape)
    phase = rng.uniform(0, 2 * np.pi, amp.shape)
    if motion == "still":
        amp = amp * 0.0
    # continuous: the envelope's fall would start past the session's end
    rest_end = -1.0 if motion == "continuous" else 1.5
    rest_start = duration_s / 3.0 if motion == "late" else 1.5
    return SineTrajectory(
        q0, amp, freq, phase, duration_s, rest_start_s=rest_start, rest_end_s=rest_end
    )


def _probe_mass(text: str, mass: float) -> str:
    """``ur5_wrist_probe.urdf`` with the probe's mass (and inertia, scaled) set to ``mass``."""
    m0 = 0.35
    out, n = re.subn(r'<mass value="0\.35"/>', f'<mass value="{mass:.9g}"/>', text)
    if n != 1:
        raise SimulationError("the probe's mass is not where the bundled URDF keeps it")
    k = mass / m0
    return re.sub(
        r'<inertia ixx="0.00066885" ixy="0" ixz="0" iyy="0.00066885" iyz="0" izz="2.52e-05"/>',
        f'<inertia ixx="{0.00066885 * k:.9g}" ixy="0" ixz="0" iyy="{0.00066885 * k:.9g}" '
        f'iyz="0" izz="{2.52e-05 * k:.9g}"/>',
        out,
    )


def with_probe_length(text: str, length: float) -> str:
    """``ur5_wrist_probe.urdf`` with the probe's collision cylinder ``length`` (m) long from
    the same base (a description whose tool is shorter than the real one)."""
    old = (
        '<collision>\n      <origin rpy="0 0 0" xyz="0 0 0.075"/>\n'
        '      <geometry><cylinder radius="0.012" length="0.15"/></geometry>'
    )
    if old not in text:
        raise SimulationError("the probe's cylinder is not where the bundled URDF keeps it")
    return text.replace(
        old,
        f'<collision>\n      <origin rpy="0 0 0" xyz="0 0 {length / 2:.9g}"/>\n'
        f'      <geometry><cylinder radius="0.012" length="{length:.9g}"/></geometry>',
    )


def _on_mesh(
    surfaces: Any, link: str, rng: np.random.Generator, primitives: bool = False
) -> tuple[np.ndarray, np.ndarray] | None:
    """A point on the link's collision mesh (area-weighted) and the outward normal there;
    ``primitives``: on any of its shapes, boxes, cylinders and spheres too."""
    from ftlog.contact.surface import Mesh

    if primitives:
        whole = surfaces.surface(link)
        meshes = [] if whole is None else [whole]
    else:
        meshes = [m for m in surfaces.shapes(link) if isinstance(m, Mesh)]
    if not meshes:
        return None
    tri = meshes[0].tri
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1)
    k = int(rng.choice(len(tri), p=area / area.sum()))
    u, v = rng.uniform(size=2)
    if u + v > 1:
        u, v = 1 - u, 1 - v
    p = tri[k, 0] + u * (tri[k, 1] - tri[k, 0]) + v * (tri[k, 2] - tri[k, 0])
    return p, n[k] / area[k]


def _reachable(
    surfaces: Any,
    physics: Physics,
    names: list[str],
    q: np.ndarray,
    link: str,
    p_link: np.ndarray,
    n_link: np.ndarray,
) -> bool:
    """No link's mesh lies on the outward normal's ray from the point (an obstacle coming
    from outside along it meets this point first)."""
    from ftlog.contact.surface import Mesh, mesh_entry

    r, t = physics.link_pose(names, q, link)
    p_w, n_w = r @ p_link + t, r @ n_link
    for other in surfaces.urdf.links:
        meshes = [m for m in surfaces.shapes(other) if isinstance(m, Mesh)]
        if not meshes:
            continue
        ro, to = physics.link_pose(names, q, other)
        o, d = ro.T @ (p_w - to), ro.T @ (-n_w)  # the ray from outside towards the point
        for m in meshes:
            hit = mesh_entry(m, o - 2.0 * d, d)  # from 2 m out, along the inward direction
            if hit is not None and hit[0] < 2.0 - 1e-6:
                return False
    return True


def _contacts(
    urdf_text: str,
    traj: Trajectory,
    links: list[str],
    times: list[float],
    rng: np.random.Generator,
    physics: Physics,
    names: list[str],
    surfaces: Any = None,
    primitives: bool = False,
) -> list[ContactSpec]:
    """Contacts at points a few cm off each link's axis, pushing into the link; with
    ``surfaces`` (the links' meshes found), at points on each link's collision mesh, pushing
    against its outward normal (``primitives``: on its boxes, cylinders and spheres too)."""
    urdf = parse_urdf(urdf_text)
    out = []
    for link, t0 in zip(links, times, strict=True):
        kids = urdf.child_joints.get(link, [])
        end = urdf.joints[kids[0]].parent_T_joint.translation if kids else np.zeros(3)
        axis = unit_vector(end) if np.linalg.norm(end) > 1e-6 else np.array([0.0, 0.0, 1.0])
        off_dir = random_perpendicular(axis, rng)
        p_link = end * rng.uniform(0.3, 0.9) + off_dir * rng.uniform(0.03, 0.06)
        on = None
        if surfaces is not None:  # a point an obstacle can reach: nothing behind it
            qp, _, _ = traj.state(np.array([t0 + 0.2]))
            for _ in range(50):
                on = _on_mesh(surfaces, link, rng, primitives)
                if on is None or _reachable(surfaces, physics, names, qp[0], link, *on):
                    break
        if on is not None:
            p_link, off_dir = on
        dur = rng.uniform(0.15, 0.40)
        qp, _, _ = traj.state(np.array([t0 + dur / 2]))
        r, _ = physics.link_pose(names, qp[0], link)
        out.append(_push(link, p_link, t0, dur, r, off_dir, (30.0, 150.0), rng))
    return out


def moving_6dof(
    seed: int = 1,
    duration_s: float = 30.0,
    motion: str = "sine",
    turn: bool = True,
    package_paths: list[Path] | None = None,
    no_turn_share: float = 0.0,
    two_entry: bool = False,
    **kw: Any,
) -> tuple[SessionSpec, list[str]]:
    """UR5 on a base sensor, moving through eight contacts of 30–150 N, 150–400 ms,
    turning 8–30°, on links past the first, 3–6 cm off the link axes. ``two_entry`` (with
    ``package_paths``): each push's line of action also enters another link's mesh
    (:func:`_two_entry`), so that a push that never turns cannot tell the two apart."""
    rng = np.random.default_rng(seed)
    text = bundled_urdf("ur5_ft.urdf")
    traj = _ur5_trajectory(duration_s, rng, motion)
    spec = SessionSpec("moving-6dof", text, "ft_sensor", traj, seed=seed, **kw)
    n = max(1, int((duration_s - 6.0) // 3.0) + 1)
    times = [3.5 + 3.0 * i for i in range(n)]
    links = [UR5_CONTACT_LINKS[i % len(UR5_CONTACT_LINKS)] for i in range(n)]
    phys = Physics(spec, np.random.default_rng(seed + 1000))
    surfaces = None
    if package_paths:  # contacts on the collision meshes, where they are found
        from ftlog.contact.surface import Surfaces

        surfaces = Surfaces(parse_urdf(text), package_paths)
    spec.contacts = _contacts(text, traj, links, times, rng, phys, UR5_JOINTS, surfaces)
    if two_entry:
        if surfaces is None:
            raise SimulationError("two-entry pushes need the meshes (package_paths)")
        spec.contacts = _two_entry(spec.contacts, traj, surfaces, phys, UR5_JOINTS, rng)
    if not turn:
        spec.contacts = [replace(c, turn_rad=0.0) for c in spec.contacts]
    spec.contacts = _steady_share(spec.contacts, no_turn_share, seed)
    return spec, UR5_JOINTS


def _two_entry(
    contacts: list[ContactSpec],
    traj: Trajectory,
    surfaces: Any,
    physics: Physics,
    names: list[str],
    rng: np.random.Generator,
    tries: int = 2000,
) -> list[ContactSpec]:
    """Each contact moved to a point of its link's mesh (an obstacle can reach it: nothing on
    its outward normal) and given a direction whose line of action, at the contact's peak
    pose, also enters another link's mesh 4-40 cm away (beyond the point along the force,
    or before it), within 40° of the point's inward normal: the wrench of a push that never
    turns gives that line and nothing to tell the two entries apart. A contact for which
    no such line is found in ``tries`` draws is kept as it was."""
    from ftlog.contact.surface import Mesh, mesh_entry

    meshed = [
        ln for ln in surfaces.urdf.links if any(isinstance(m, Mesh) for m in surfaces.shapes(ln))
    ]
    out = []
    for c in contacts:
        qp, _, _ = traj.state(np.array([c.t_peak_s]))
        q = qp[0]
        ra, ta = physics.link_pose(names, q, c.link)
        others = [ln for ln in meshed if ln != c.link]
        posed = {ln: physics.link_pose(names, q, ln) for ln in others}
        found = None
        for _ in range(tries):
            on = _on_mesh(surfaces, c.link, rng)
            if on is None:
                break
            p_link, n_link = on
            if not _reachable(surfaces, physics, names, q, c.link, p_link, n_link):
                continue
            other = others[int(rng.integers(len(others)))]
            hit = _on_mesh(surfaces, other, rng)
            if hit is None:
                continue
            rb, tb = posed[other]
            p_w, n_w = ra @ p_link + ta, ra @ n_link
            q_w = rb @ hit[0] + tb
            gap = float(np.linalg.norm(q_w - p_w))
            if not 0.04 <= gap <= 0.40:
                continue
            d = (q_w - p_w) / gap  # beyond the point, along the force
            if rng.random() < 0.5:
                d = -d  # or before it: the line enters the other link first
            if d @ -n_w < math.cos(math.radians(40.0)):
                continue
            mb = next(m for m in surfaces.shapes(other) if isinstance(m, Mesh))
            o_b, d_b = rb.T @ (p_w - tb), rb.T @ d
            enters = mesh_entry(mb, o_b - 3.0 * d_b, d_b)
            if enters is None:
                continue
            found = (p_link, d)
            break
        if found is None:
            out.append(c)
            continue
        out.append(
            replace(
                c,
                p_link=found[0],
                direction=found[1],
                turn_axis=random_perpendicular(found[1], rng),
            )
        )
    return out


def _steady_share(contacts: list[ContactSpec], share: float, seed: int) -> list[ContactSpec]:
    """That share of the contacts (drawn with their own generator, so the rest of the
    session is the one without) made pushes whose direction never turns."""
    if share <= 0.0:
        return contacts
    steady = np.random.default_rng(seed + 2000).random(len(contacts)) < share
    return [replace(c, turn_rad=0.0) if s else c for c, s in zip(contacts, steady, strict=True)]


def free_6dof(
    seed: int = 2, duration_s: float = 60.0, motion: str = "sine", **kw: Any
) -> tuple[SessionSpec, list[str]]:
    """UR5 on a base sensor, moving with no contact at all (false-alarm check)."""
    rng = np.random.default_rng(seed)
    traj = _ur5_trajectory(duration_s, rng, motion)
    return SessionSpec(
        "free-6dof", bundled_urdf("ur5_ft.urdf"), "ft_sensor", traj, seed=seed, **kw
    ), UR5_JOINTS


def wrist_probe(
    seed: int = 3,
    duration_s: float = 30.0,
    motion: str = "sine",
    tool_mass: float | None = None,
    urdf_tool_mass: float | None = None,
    light: bool = False,
    turn: bool = True,
    no_turn_share: float = 0.0,
    near_end: bool = False,
    urdf_probe_length: float | None = None,
    **kw: Any,
) -> tuple[SessionSpec, list[str]]:
    """UR5 with a six-axis sensor at the wrist carrying a 150 mm probe, moving; nine contacts
    of 10–40 N, 150–400 ms, turning 8–30°, at points on the probe's surface (``near_end``:
    within 15 mm of its free end).

    ``tool_mass``: the real probe's mass (kg; default the URDF's 0.35); ``urdf_tool_mass``:
    the mass the recorded URDF gives it (0: a tool the URDF gives no mass). ``light``:
    pushes of 1–2 N lasting 3 s whose force oscillates at 10 Hz (stick-slip), one every 8 s.
    ``turn`` False: pushes whose direction never turns (an obstacle pushing steadily).
    ``urdf_probe_length``: the probe's length in the recorded URDF (m; the real one is
    0.15): shorter, the pushes near its end are outside its recorded shape.
    """
    rng = np.random.default_rng(seed)
    text = bundled_urdf("ur5_wrist_probe.urdf")
    recorded = None
    if urdf_tool_mass is not None:
        recorded = _probe_mass(text, urdf_tool_mass)
    if urdf_probe_length is not None:
        recorded = with_probe_length(recorded or text, urdf_probe_length)
    if tool_mass is not None:
        text = _probe_mass(text, tool_mass)
    traj = _ur5_trajectory(duration_s, rng, motion)
    name = "light-push" if light else "wrist-probe"
    spec = SessionSpec(name, text, "ft_wrist", traj, seed=seed, recorded_urdf=recorded, **kw)
    if light:
        spec.contacts = _light_pushes(traj, duration_s, rng, spec, near_end)
        return spec, UR5_JOINTS
    phys = Physics(spec, np.random.default_rng(seed + 1000))
    n = max(1, int((duration_s - 6.0) // 3.0) + 1)
    contacts = []
    for i in range(n):
        t0 = 3.5 + 3.0 * i
        dur = rng.uniform(0.15, 0.40)
        ang = rng.uniform(0, 2 * np.pi)
        radial = np.array([np.cos(ang), np.sin(ang), 0.0])
        z = rng.uniform(0.04, 0.15) if not near_end else rng.uniform(0.135, 0.15)
        p_link = radial * 0.012 + np.array([0.0, 0.0, z])
        qp, _, _ = traj.state(np.array([t0 + dur / 2]))
        r, _ = phys.link_pose(UR5_JOINTS, qp[0], "probe")
        c = _push("probe", p_link, t0, dur, r, radial, (10.0, 40.0), rng)
        contacts.append(c if turn else replace(c, turn_rad=0.0))
    contacts = _steady_share(contacts, no_turn_share, seed)
    spec.contacts = contacts
    return spec, UR5_JOINTS


def _light_pushes(
    traj: Trajectory,
    duration_s: float,
    rng: np.random.Generator,
    spec: SessionSpec,
    near_end: bool = False,
) -> list[ContactSpec]:
    """Pushes of 1–2 N on the probe, 3 s long, oscillating at 10 Hz between half and all of
    their peak (a finger or a soft object sticking and slipping), one every 8 s; with
    ``near_end``, within 15 mm of the probe's free end."""
    phys = Physics(spec, np.random.default_rng(spec.seed + 1000))
    out = []
    along = (0.135, 0.15) if near_end else (0.06, 0.15)
    for t0 in np.arange(3.5, duration_s - 4.0, 8.0):
        ang = rng.uniform(0, 2 * np.pi)
        radial = np.array([np.cos(ang), np.sin(ang), 0.0])
        p_link = radial * 0.012 + np.array([0.0, 0.0, rng.uniform(*along)])
        qp, _, _ = traj.state(np.array([t0 + 1.5]))
        r, _ = phys.link_pose(UR5_JOINTS, qp[0], "probe")
        c = _push("probe", p_link, float(t0), 3.0, r, radial, (2.0, 2.0), rng)
        out.append(replace(c, osc_hz=10.0, osc_depth=0.5, plateau=True))
    return out


def light_push(seed: int = 4, duration_s: float = 20.0, **kw: Any) -> tuple[SessionSpec, list[str]]:
    """The wrist probe pushed lightly (1–2 N, 3 s, oscillating at 10 Hz)."""
    return wrist_probe(seed, duration_s, light=True, **kw)


#: the bundled probe's centre of mass in the sensor frame (``ur5_wrist_probe.urdf``), m
PROBE_COM_SENSOR_M = (0.0, 0.0, 0.095)


def _translating(duration_s: float, rng: np.random.Generator) -> PtpTrajectory:
    """Trapezoidal point-to-point moves of the UR5's shoulder-lift and elbow joints, the
    first wrist joint turning back by their sum: the three axes are parallel, so the wrist
    keeps its orientation and the flange only translates (in a vertical plane, 10–30 cm),
    holding 0–0.6 s between moves (a robot that never tilts its tool)."""
    q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
    reach = np.array([0.0, 0.6, 0.8, 0.0, 0.0, 0.0])
    traj = ptp_moves(q0, reach, duration_s, rng)
    wp = traj.waypoints.copy()
    wp[:, 3] = q0[1] + q0[2] + q0[3] - wp[:, 1] - wp[:, 2]
    return replace(traj, waypoints=wp)


def tool_translate(
    seed: int = 5,
    duration_s: float = 90.0,
    tool_mass: float | None = None,
    urdf_tool_mass: float | None = 0.0,
    **kw: Any,
) -> tuple[SessionSpec, list[str]]:
    """The UR5 wrist probe on a robot that never turns it (:func:`_translating`); pushes of
    3–15 N, 150–400 ms, turning 8–30°, on the probe's side, one every 11 s.

    ``tool_mass``: the real probe's mass (kg; default drawn in 0.4–1.2); ``urdf_tool_mass``:
    the mass the recorded URDF gives it (default 0: a tool modelled massless; None: the
    real one)."""
    rng = np.random.default_rng(seed)
    mass = float(rng.uniform(0.4, 1.2)) if tool_mass is None else tool_mass
    text = _probe_mass(bundled_urdf("ur5_wrist_probe.urdf"), mass)
    recorded = None
    if urdf_tool_mass is not None:
        recorded = _probe_mass(bundled_urdf("ur5_wrist_probe.urdf"), urdf_tool_mass)
    traj = _translating(duration_s, rng)
    tool = (mass, PROBE_COM_SENSOR_M) if recorded is not None else None
    spec = SessionSpec(
        "tool-translate",
        text,
        "ft_wrist",
        traj,
        seed=seed,
        recorded_urdf=recorded,
        tool=tool,
        **kw,
    )
    phys = Physics(spec, np.random.default_rng(seed + 1000))
    contacts = []
    for t0 in np.arange(4.0, duration_s - 3.0, 11.0):
        dur = rng.uniform(0.15, 0.40)
        ang = rng.uniform(0, 2 * np.pi)
        radial = np.array([np.cos(ang), np.sin(ang), 0.0])
        p_link = radial * 0.012 + np.array([0.0, 0.0, rng.uniform(0.04, 0.15)])
        qp, _, _ = traj.state(np.array([t0 + dur / 2]))
        r, _ = phys.link_pose(UR5_JOINTS, qp[0], "probe")
        contacts.append(_push("probe", p_link, float(t0), dur, r, radial, (3.0, 15.0), rng))
    spec.contacts = contacts
    return spec, UR5_JOINTS


def sliding(
    seed: int = 8, duration_s: float = 60.0, motion: str = "sine", **kw: Any
) -> tuple[SessionSpec, list[str]]:
    """UR5 on a base sensor, moving; contacts of 30–150 N on links past the first that
    last 1–2.5 s and slide 4–6 cm along their links (a hand wiping along an arm) while the
    force turns 8–30°, one every 3.5 s."""
    rng = np.random.default_rng(seed)
    text = bundled_urdf("ur5_ft.urdf")
    traj = _ur5_trajectory(duration_s, rng, motion)
    spec = SessionSpec("sliding", text, "ft_sensor", traj, seed=seed, **kw)
    phys = Physics(spec, np.random.default_rng(seed + 1000))
    n = max(1, int((duration_s - 6.0) // 3.5) + 1)
    times = [2.0 + 3.5 * i for i in range(n)]
    links = [UR5_CONTACT_LINKS[i % len(UR5_CONTACT_LINKS)] for i in range(n)]
    contacts = _contacts(text, traj, links, times, rng, phys, UR5_JOINTS)
    urdf = parse_urdf(text)
    out = []
    for c in contacts:
        kids = urdf.child_joints.get(c.link, [])
        end = urdf.joints[kids[0]].parent_T_joint.translation if kids else np.zeros(3)
        axis = unit_vector(end) if np.linalg.norm(end) > 1e-6 else np.array([0.0, 0.0, 1.0])
        sign = 1.0 if rng.random() < 0.5 else -1.0
        out.append(
            replace(
                c,
                duration_s=float(rng.uniform(1.0, 2.5)),
                slide=sign * axis * rng.uniform(0.04, 0.06),
            )
        )
    spec.contacts = out
    return spec, UR5_JOINTS


def hand_guided(
    seed: int = 7, duration_s: float = 60.0, motion: str = "sine", **kw: Any
) -> tuple[SessionSpec, list[str]]:
    """UR5 on a base sensor, moving, a person's hand on its last link for 70 % of the session
    (three holds, each 7/30 of it, of 6–15 N swelling and easing at 0.1–0.2 Hz, turning
    10–40°), and 16 pushes of 12–25 N, 150–400 ms, on links past the first, in the gaps
    between the holds."""
    rng = np.random.default_rng(seed)
    text = bundled_urdf("ur5_ft.urdf")
    traj = _ur5_trajectory(duration_s, rng, motion)
    spec = SessionSpec("hand-guided", text, "ft_sensor", traj, seed=seed, **kw)
    phys = Physics(spec, np.random.default_rng(seed + 1000))
    hold, gap = 0.7 * duration_s / 3, 0.3 * duration_s / 4
    holds = [gap + k * (hold + gap) for k in range(3)]
    hands = _contacts(text, traj, ["wrist_3_link"] * 3, holds, rng, phys, UR5_JOINTS)
    hands = [
        replace(
            c,
            duration_s=hold,
            peak_n=15.0,
            plateau=True,
            osc_hz=float(rng.uniform(0.1, 0.2)),
            osc_depth=0.6,
            turn_rad=math.radians(rng.uniform(10.0, 40.0)),
        )
        for c in hands
    ]
    # four pushes in each gap between the holds (and before the first, after the last)
    starts = [k * (hold + gap) for k in range(4)]
    times = [t0 + gap * (i + 0.5) / 4.2 for t0 in starts for i in range(4)]
    links = [UR5_CONTACT_LINKS[i % len(UR5_CONTACT_LINKS)] for i in range(len(times))]
    pushes = _contacts(text, traj, links, times, rng, phys, UR5_JOINTS)
    pushes = [replace(c, peak_n=float(rng.uniform(12.0, 25.0))) for c in pushes]
    spec.contacts = sorted(hands + pushes, key=lambda c: c.t_start_s)
    return spec, UR5_JOINTS


def _any_trajectory(
    urdf: Any,
    names: list[str],
    duration_s: float,
    rng: np.random.Generator,
    motion: str,
    held: dict[str, float] | None = None,
) -> Trajectory:
    """Sums of sines about the middle of each joint's limits (0 without limits), a fifth of
    its range (at most 0.5 rad or 5 cm) each, the ``held`` joints still at their values;
    rests as :func:`_ur5_trajectory`'s."""
    _check_motion(motion)
    n = len(names)
    q0, reach = np.zeros(n), np.zeros(n)
    for i, name in enumerate(names):
        if held and name in held:
            q0[i] = held[name]
            continue
        j = urdf.joints[name]
        cap = 0.05 if j.type == "prismatic" else 0.5
        if math.isfinite(j.lower) and math.isfinite(j.upper) and j.upper > j.lower:
            q0[i] = 0.5 * (j.lower + j.upper)
            reach[i] = min(cap, 0.2 * (j.upper - j.lower))
        else:
            reach[i] = cap
    amp = rng.uniform(0.5, 1.0, (n, 2)) * reach[:, None] / 2.0
    return _sines(q0, amp, duration_s, rng, motion)


def _massive(urdf: Any, link: str) -> bool:
    inertial = urdf.links[link].inertial
    return inertial is not None and inertial.mass > 0


def any_robot(
    seed: int = 1,
    duration_s: float = 30.0,
    motion: str = "sine",
    robot_urdf: Path | None = None,
    sensor_link: str | None = None,
    turn: bool = True,
    no_turn_share: float = 0.0,
    package_paths: list[Path] | None = None,
    held_joints: dict[str, float] | None = None,
    **kw: Any,
) -> tuple[SessionSpec, list[str]]:
    """Any robot description (``robot_urdf``) on a sensor at its root link (or at
    ``sensor_link``, a link with one fixed child joint), every movable joint moving about the
    middle of its limits; contacts of 30–150 N, 150–400 ms, turning 8–30°, on the links its
    revolute joints carry (the last first) or on those the sensor carries: on their
    collision shapes (meshes found under ``package_paths``, or primitives) where an
    obstacle can reach them, else a few cm off their axes."""
    if robot_urdf is None:
        raise SimulationError("any-robot needs the robot's description: --robot-urdf FILE")
    if is_xacro(Path(robot_urdf)):  # its arguments are the user's to give (Franka's gazebo:=true)
        raise SimulationError(
            f"{robot_urdf} is a xacro: expand it first (xacro FILE NAME:=VALUE … > robot.urdf)"
            " and give the URDF"
        )
    try:
        text = Path(robot_urdf).read_text(encoding="utf-8")
    except OSError as exc:
        raise SimulationError(f"cannot read {robot_urdf}: {exc.strerror}") from None
    urdf = parse_urdf(text)
    sensor = sensor_link or urdf.root
    names = urdf.moving_joints()
    rng = np.random.default_rng(seed)
    held = dict(held_joints or {})
    traj = _any_trajectory(urdf, names, duration_s, rng, motion, held)
    spec = SessionSpec("any-robot", text, sensor, traj, seed=seed, held_joints=held, **kw)
    if sensor == urdf.root:  # the links the revolute joints carry
        carried = [urdf.joints[n].child for n in names if urdf.joints[n].type != "prismatic"]
    else:  # the links the sensor carries: the tool's
        carried, todo = [], [sensor]
        while todo:
            ln = todo.pop()
            kids = [urdf.joints[j].child for j in urdf.child_joints.get(ln, [])]
            carried += kids
            todo += kids
    carried = [ln for ln in carried if _massive(urdf, ln)] or carried
    if not carried:
        raise SimulationError(f"nothing with a mass for a contact on, carried by {sensor}")
    n = max(1, int((duration_s - 6.0) // 3.0) + 1)
    times = [3.5 + 3.0 * i for i in range(n)]
    order = carried[::-1]
    links = [order[i % len(order)] for i in range(n)]
    phys = Physics(spec, np.random.default_rng(seed + 1000))
    from ftlog.contact.surface import Surfaces

    # on the links' shapes where they have any (meshes found under package_paths, or
    # primitives), else a few cm off their axes
    surfaces = Surfaces(urdf, package_paths or [], Path(robot_urdf).parent)
    spec.contacts = _contacts(text, traj, links, times, rng, phys, names, surfaces, True)
    if not turn:
        spec.contacts = [replace(c, turn_rad=0.0) for c in spec.contacts]
    spec.contacts = _steady_share(spec.contacts, no_turn_share, seed)
    return spec, names


SCENARIOS: dict[str, Callable[..., tuple[SessionSpec, list[str]]]] = {
    "moving-6dof": moving_6dof,
    "any-robot": any_robot,
    "free-6dof": free_6dof,
    "wrist-probe": wrist_probe,
    "light-push": light_push,
    "tool-translate": tool_translate,
    "hand-guided": hand_guided,
    "sliding": sliding,
}


PAPER_SCENARIOS = ("paper-exp1", "paper-exp2")


def run_scenario(name: str, out: Path, **options: Any) -> dict[str, Any]:
    """Make scenario ``name`` and write it to ``out``; returns its ground truth."""
    if name not in SCENARIOS:
        raise SimulationError(
            f"unknown scenario {name!r}; choose from {', '.join([*SCENARIOS, *PAPER_SCENARIOS])}"
        )
    spec, names = SCENARIOS[name](**options)
    return simulate(spec, names, out)
