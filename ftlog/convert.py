"""``ftlog convert``: only the reader — the aligned frame table as parquet, no analysis."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ftlog.dynamics.model import build_model
from ftlog.dynamics.urdf import load_urdf, parse_urdf
from ftlog.errors import FtlogError
from ftlog.export.tables import write_columns_parquet
from ftlog.io.session import Paths, read_session
from ftlog.timeline.frames import build_frames

__all__ = ["convert"]


def convert(
    session: Paths,
    out: Path,
    urdf: Path | None = None,
    wrench_topic: str | None = None,
    joints_topic: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[str]:
    """Write ``session``'s frame table to ``out``; returns the warnings.

    The joints are the URDF's moving joints beyond the sensor when a robot model is at hand
    (``urdf``, or ``/robot_description`` in the recording), else every joint the JointState
    messages name, in their order.
    """
    rec = read_session(session, wrench_topic, joints_topic, progress)
    warnings = list(rec.warnings)
    joints = list(rec.joints.names)
    text_or_file = urdf or rec.robot_description
    if text_or_file is not None:
        try:
            model_urdf = load_urdf(urdf) if urdf else parse_urdf(rec.robot_description or "")
            joints = build_model(model_urdf, rec.wrench.frame_id).joint_names
        except FtlogError as exc:
            warnings.append(f"robot model not used ({exc}); joints in message order")
    frames = build_frames(rec.wrench, rec.joints, joints, warnings=warnings)
    write_columns_parquet(frames.columns(), out)
    return warnings
