"""The robot of a session: its URDF (a file or the recorded ``/robot_description``), the
sensor link it is cut at, and what the recording's layout needs mapped onto it (joints
published without names, a choice among several wrench topics)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ftlog.dynamics.model import RobotModel, build_model
from ftlog.dynamics.resources import mesh_report, mesh_sources, package_paths
from ftlog.dynamics.sensor_link import likely_link
from ftlog.dynamics.urdf import Pose, Urdf, load_urdf, parse_urdf, rpy_to_matrix
from ftlog.dynamics.xacro_run import expand, is_xacro
from ftlog.errors import FtlogError, ModelError
from ftlog.io.recording import UNNAMED, JointStream, Recording, WrenchStream
from ftlog.io.session import WrenchChooser
from ftlog.io.tf import resolve, wrench_in
from ftlog.options import AnalyzeOptions
from ftlog.timeline.wrap import unwrap_continuous

__all__ = [
    "load_model",
    "normalize",
    "scaled",
    "session_model",
    "session_urdf",
    "wrench_chooser",
]


def session_urdf(description: str | None, fmt: str, opts: AnalyzeOptions) -> tuple[Urdf, str]:
    """``opts.urdf`` (a URDF, or xacro expanded with ``opts.xacro_args``) or the recorded
    description, and where it came from."""
    if opts.urdf is not None:
        if is_xacro(opts.urdf):
            text = expand(opts.urdf, opts.xacro_args, package_paths(opts.package_paths))
            return parse_urdf(text, str(opts.urdf)), f"{opts.urdf} (xacro)"
        return load_urdf(opts.urdf), str(opts.urdf)
    if description:
        return parse_urdf(description, "/robot_description"), "/robot_description"
    if fmt.startswith("ros1-bag"):
        raise ModelError(
            "no robot model: ROS 1 bags do not record /robot_description (it is a parameter, "
            "not a topic); give the URDF with --urdf"
        )
    raise ModelError(
        "no robot model: the recording has no /robot_description; give the URDF with --urdf"
    )


def wrench_chooser(opts: AnalyzeOptions) -> WrenchChooser:
    """Among several wrench topics, the one whose ``frame_id`` is the sensor: the
    ``--sensor-frame``, else the only one naming a link of the URDF."""

    def choose(cands: list[tuple[str, str]], description: str | None) -> str | None:
        if opts.sensor_frame:
            hit = [t for t, f in cands if f == opts.sensor_frame]
            return hit[0] if len(hit) == 1 else None
        try:
            urdf, _ = session_urdf(description, "", opts)
        except ModelError:
            return None
        hit = [t for t, f in cands if f in urdf.links]
        return hit[0] if len(hit) == 1 else None

    return choose


def load_model(
    urdf: Urdf,
    sensor: str,
    payload: tuple[float, float, float, float] | None = None,
    external: bool = False,
) -> RobotModel:
    """The robot model cut at the ``sensor`` link, with a tool ``payload`` (kg and its centre
    of mass in the sensor frame, m) the URDF does not describe; ``external``: the wrench is
    an arm's estimate of the external wrench alone (nothing of the robot's load predicted)."""
    model = build_model(urdf, sensor, payload=payload)
    return replace(model, external=True) if external else model


def normalize(
    rec: Recording,
    urdf: Urdf,
    opts: AnalyzeOptions,
    carry: dict[str, tuple[int, float]] | None = None,
    sensor: str | None = None,
) -> tuple[Recording, str]:
    """The recording in the URDF's terms, as a new :class:`Recording` (new streams where
    they change: the one given is left as it was), and the sensor link: the wrench in the
    link its frame hangs from (through TF, or at ``--sensor-pose``), joints recorded
    without names or under a prefix mapped onto the movable joints, continuous joints
    reported wrapped unwrapped (``carry``: a long session's blocks', see
    :func:`ftlog.timeline.wrap.unwrap_continuous`), the wrench scaled by
    ``--wrench-scale`` when given; the description's meshes' report. ``sensor``: the
    link's name when known (a block of a long session), else ``--sensor-frame`` or the
    wrench's ``frame_id``."""
    sensor = sensor or opts.sensor_frame or rec.wrench.frame_id
    if not sensor:
        links = ", ".join(list(urdf.links)[:12])
        hint = _where_the_sensor_is(rec, urdf)
        raise ModelError(
            f"the wrench on {rec.wrench.topic} names no frame (empty frame_id); name the "
            f"sensor link with --sensor-frame (the URDF's links: {links})"
            + (f"; {hint}" if hint else "")
        )
    out = replace(
        rec,
        wrench=replace(rec.wrench),
        joints=_own_joints(rec.joints, urdf),
        warnings=list(rec.warnings),
        unwrapped=dict(rec.unwrapped),
        notes=list(rec.notes),
    )
    sensor = _layout(out, urdf, sensor, carry, opts)
    if carry is None:  # (a block of a long session: the head's report stands)
        base = opts.urdf.parent if opts.urdf is not None else None
        paths = package_paths(opts.package_paths)
        out.mesh_note = mesh_report(urdf, paths, base)
        out.mesh_sources = [s.line() for s in mesh_sources(urdf, paths, base)]
    return out, sensor


def session_model(rec: Recording, opts: AnalyzeOptions) -> tuple[RobotModel, str, Recording]:
    """A session's robot: the model (:func:`load_model` of ``--urdf`` or the recorded
    description), where it came from, and the recording :func:`normalize`-d to it."""
    urdf, source = session_urdf(rec.robot_description, rec.format, opts)
    rec, sensor = normalize(rec, urdf, opts)
    return load_model(urdf, sensor, opts.payload, opts.wrench_kind == "external"), source, rec


def _own_joints(joints: JointStream, urdf: Urdf) -> JointStream:
    """A copy of ``joints`` that :func:`_layout` may change in place: its names always,
    its arrays where positions are to be mapped (recorded without names) or unwrapped."""
    names = list(joints.names)
    mapped = any(n.startswith(UNNAMED) for n in names)
    wraps = any(j.type == "continuous" and n in names for n, j in urdf.joints.items())
    if mapped or wraps:
        return replace(
            joints, names=names, position=joints.position.copy(), velocity=joints.velocity.copy()
        )
    return replace(joints, names=names)


def _where_the_sensor_is(rec: Recording, urdf: Urdf) -> str | None:
    """A hint of the sensor's link from its readings (:func:`likely_link`), or None when
    the recording cannot say (joints the URDF does not name, too few frames)."""
    from ftlog.timeline.frames import build_frames

    try:
        joints = urdf.moving_joints()  # (link_fits builds the root's model itself)
        rec.joints.map_unnamed(urdf.moving_joints())  # (the analysis stops here anyway)
        fr = build_frames(rec.wrench, rec.joints, joints)
        rows = np.flatnonzero(fr.valid)
        rows = rows[np.linspace(0, rows.size - 1, min(rows.size, 5000)).astype(np.int64)]
        return likely_link(urdf, joints, fr.q[rows], fr.wrench[rows, :3]) if rows.size else None
    except FtlogError:
        return None


def _layout(
    rec: Recording,
    urdf: Urdf,
    sensor: str,
    carry: dict[str, tuple[int, float]] | None,
    opts: AnalyzeOptions,
) -> str:
    """Put ``rec`` in the URDF's terms, in place (:func:`normalize` gives it its own copy
    first); returns the sensor link. See :func:`normalize`."""
    pose = opts.sensor_pose
    if pose is not None and sensor in urdf.links:
        _at_given_pose(rec, sensor, pose)
    elif pose is not None:
        raise ModelError(
            f"--sensor-pose places the wrench's frame in a URDF link: --sensor-frame "
            f"{sensor!r} is not one (links: {', '.join(list(urdf.links)[:8])}…)"
        )
    elif sensor not in urdf.links:
        sensor = _through_tf(rec, urdf, sensor)
    if opts.wrench_scale is not None and opts.wrench_scale != (1.0, 1.0):
        rec.wrench = scaled(rec.wrench, opts.wrench_scale)
    moving = [j for j in urdf.moving_joints() if j not in opts.fixed_joints]
    note = rec.joints.map_unnamed(moving)
    if note:
        rec.warnings.append(note)
    note = rec.joints.map_prefixed(moving, opts.joint_prefix)
    if note:
        rec.warnings.append(note)
    continuous = [n for n, j in urdf.joints.items() if j.type == "continuous"]
    for name, k in unwrap_continuous(rec.joints, continuous, carry).items():
        rec.unwrapped[name] = rec.unwrapped.get(name, 0) + k
    return sensor


def scaled(w: WrenchStream, factors: tuple[float, float]) -> WrenchStream:
    """The wrench stream with its forces and moments multiplied by ``factors`` (a new
    stream and array)."""
    k = np.repeat(np.asarray(factors, dtype=np.float64), 3)
    return replace(w, wrench=w.wrench * k)


def _at_given_pose(
    rec: Recording, link: str, pose: tuple[float, float, float, float, float, float]
) -> None:
    """The wrench, measured in a frame at ``pose`` (x, y, z, roll, pitch, yaw) in ``link``,
    expressed in ``link`` (``rec.wrench`` changed, ``rec.frame_note`` set)."""
    link_T_frame = Pose(rpy_to_matrix(*pose[3:]), np.asarray(pose[:3], dtype=float))
    rec.wrench.wrench = wrench_in(link_T_frame, rec.wrench.wrench)
    frame = rec.wrench.frame_id or "(none)"
    xyz = ", ".join(f"{v:.4g}" for v in pose[:3])
    rpy = ", ".join(f"{v:.4g}" for v in pose[3:])
    rec.frame_note = (
        f"the wrench's frame `{frame}` placed by --sensor-pose in link `{link}` at ({xyz}) m, "
        f"roll-pitch-yaw ({rpy}) rad; the wrench is expressed in `{link}` (moments about its "
        "origin)"
    )


def _through_tf(rec: Recording, urdf: Urdf, frame: str) -> str:
    """The URDF link a sensor frame hangs from in the recording's TF tree; the wrench is
    then expressed in that link (``rec.wrench`` changed, ``rec.frame_note`` set)."""
    found = resolve(frame, set(urdf.links), rec.tf)
    if found is None:
        tf_frames = sorted({e.child for e in rec.tf} | {e.parent for e in rec.tf})
        listed = ", ".join(tf_frames[:10]) if tf_frames else "none recorded"
        links = ", ".join(list(urdf.links)[:8])
        raise ModelError(
            f"the wrench's frame {frame!r} is not a URDF link and no fixed /tf_static or /tf "
            f"transform joins it to one (TF frames: {listed}; links: {links}…); name the "
            "sensor link with --sensor-frame"
        )
    link, link_T_frame, hops = found
    rec.wrench.wrench = wrench_in(link_T_frame, rec.wrench.wrench)
    xyz = ", ".join(f"{v:.4g}" for v in link_T_frame.translation)
    rec.frame_note = (
        f"the wrench's frame `{frame}` is not a URDF link: resolved through TF ({hops} "
        f"transform(s)) to link `{link}`, offset ({xyz}) m; the wrench is expressed in "
        f"`{link}` (moments about its origin)"
    )
    return link
