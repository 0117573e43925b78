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
from ftlog.io.recording import Recording
from ftlog.io.session import WrenchChooser
from ftlog.io.tf import resolve, wrench_in
from ftlog.options import AnalyzeOptions
from ftlog.timeline.wrap import unwrap_continuous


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


def load_model(rec: Recording, opts: AnalyzeOptions) -> tuple[RobotModel, str]:
    """The robot model of a session: ``opts.urdf`` or the recorded ``/robot_description``,
    cut at ``opts.sensor_frame`` or the wrench's ``frame_id``; and where it came from.
    Joint positions recorded without names are mapped onto the URDF's movable joints here
    (a warning in ``rec.warnings``)."""
    urdf, source = session_urdf(rec.robot_description, rec.format, opts)
    sensor = opts.sensor_frame or rec.wrench.frame_id
    if not sensor:
        links = ", ".join(list(urdf.links)[:12])
        hint = _where_the_sensor_is(rec, urdf)
        raise ModelError(
            f"the wrench on {rec.wrench.topic} names no frame (empty frame_id); name the "
            f"sensor link with --sensor-frame (the URDF's links: {links})"
            + (f"; {hint}" if hint else "")
        )
    sensor = apply_layout(rec, urdf, sensor, opts=opts)
    base = opts.urdf.parent if opts.urdf is not None else None
    paths = package_paths(opts.package_paths)
    rec.mesh_note = mesh_report(urdf, paths, base)
    rec.mesh_sources = [s.line() for s in mesh_sources(urdf, paths, base)]
    model = build_model(urdf, sensor, payload=opts.payload)
    if opts.wrench_kind == "external":
        model = replace(model, external=True)
    return model, source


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


def apply_layout(
    rec: Recording,
    urdf: Urdf,
    sensor: str,
    carry: dict[str, tuple[int, float]] | None = None,
    opts: AnalyzeOptions | None = None,
) -> str:
    """Put ``rec`` in the URDF's terms: the wrench in the link its frame hangs from (through
    TF); joint positions recorded without names, or under a prefix (``opts.joint_prefix``
    where there are several), mapped onto the movable joints (notes in ``rec.warnings``);
    continuous joints reported wrapped unwrapped (counted in ``rec.unwrapped``; ``carry``:
    a long session's blocks', see :func:`ftlog.timeline.wrap.unwrap_continuous`); the wrench
    scaled by ``opts.wrench_scale`` when given. Returns the sensor link."""
    pose = opts.sensor_pose if opts is not None else None
    if pose is not None and sensor in urdf.links:
        _at_given_pose(rec, sensor, pose)
    elif pose is not None:
        raise ModelError(
            f"--sensor-pose places the wrench's frame in a URDF link: --sensor-frame "
            f"{sensor!r} is not one (links: {', '.join(list(urdf.links)[:8])}…)"
        )
    elif sensor not in urdf.links:
        sensor = _through_tf(rec, urdf, sensor)
    if opts is not None and opts.wrench_scale is not None and opts.wrench_scale != (1.0, 1.0):
        scale_wrench(rec, opts.wrench_scale)
    held = opts.fixed_joints if opts is not None else {}
    moving = [j for j in urdf.moving_joints() if j not in held]
    note = rec.joints.map_unnamed(moving)
    if note:
        rec.warnings.append(note)
    note = rec.joints.map_prefixed(moving, opts.joint_prefix if opts is not None else None)
    if note:
        rec.warnings.append(note)
    continuous = [n for n, j in urdf.joints.items() if j.type == "continuous"]
    for name, k in unwrap_continuous(rec.joints, continuous, carry).items():
        rec.unwrapped[name] = rec.unwrapped.get(name, 0) + k
    return sensor


def scale_wrench(rec: Recording, factors: tuple[float, float]) -> None:
    """The recorded wrench's forces and moments multiplied by ``factors`` (a new array: the
    reader's may be shared)."""
    w = rec.wrench
    k = np.repeat(np.asarray(factors, dtype=np.float64), 3)
    rec.wrench = replace(w, wrench=w.wrench * k)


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
