"""The options of one session's analysis (``ftlog analyze``, ``batch``, the Python API)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ftlog.contact.localize import LocalizeSettings
from ftlog.detect.events import DetectionSettings
from ftlog.option_schema import METHODS, NAMES, WRENCH_KINDS, settings

#: what the analysis calls with a short line at each stage (the CLI prints it on stderr)
Progress = Callable[[str], None]

__all__ = ["METHODS", "WRENCH_KINDS", "AnalyzeOptions", "analyze_options", "from_settings"]


@dataclass
class AnalyzeOptions:
    """Options of ``ftlog analyze`` (see its ``--help``; each flag's field is in
    :data:`ftlog.option_schema.OPTIONS`)."""

    urdf: Path | None = None
    wrench_topic: str | None = None
    joints_topic: str | None = None
    sensor_frame: str | None = None
    bias_mode: str = "interpolated"
    bias_window_s: tuple[float, float] | None = None
    accel_window_s: float | None = None  # None: chosen per joint from the data
    gap_periods: float = 5.0
    detection: DetectionSettings = field(default_factory=DetectionSettings)
    localize: LocalizeSettings = field(default_factory=LocalizeSettings)
    free_margin_s: float = 0.1
    method: str = "ftlog"  # or "paper" (Eqs. 5–13)
    payload: tuple[float, float, float, float] | None = None  # mass, centre of mass (sensor)
    #: the paper method's pairs: ``spread`` (across the contact, where their lines are well
    #: conditioned) or ``adjacent`` (neighbouring frames, as the reproduction's ideal sensor)
    paper_pairs: str = "spread"
    #: identify inertial parameters, bias and drift on the session first: True, False, or
    #: None (auto: when the nominal model leaves a residual over
    #: ``engine.decide.IDENTIFY_EXCESS`` × the sensor's noise, and identification lowers it)
    identify: bool | None = None
    #: how closely the URDF's boxes, cylinders and spheres follow the real surface, m
    #: (``--shape-tolerance``; meshes are taken to follow it within 1.5 mm)
    shape_tolerance_m: float = 0.01
    #: joints the recording does not carry, held at a value (``--fixed-joint NAME=VALUE``)
    fixed_joints: dict[str, float] = field(default_factory=dict)
    #: the prefix the recording's joint names carry beyond the URDF's, where several do
    #: (``--joint-prefix``; a single one is found alone)
    joint_prefix: str | None = None
    #: the tool's mass and centre of mass from the session when the sensor carries a tool
    #: only and no ``payload`` is given (``--payload none`` turns it off)
    tool_estimate: bool = True
    #: how far the joints' clock runs ahead of the wrench's, s; None: estimated (and
    #: corrected when significant) from the free motion (``--time-offset auto``)
    time_offset_s: float | None = None
    #: ``NAME:=VALUE`` arguments of a xacro description (``--xacro-arg``)
    xacro_args: dict[str, str] = field(default_factory=dict)
    #: folders holding ROS packages, for ``package://`` and ``$(find)`` (``--package-path``;
    #: a URL kept as its text)
    package_paths: list[Path | str] = field(default_factory=list)
    #: the factors (force, moment) that bring the recorded wrench to the robot's on the
    #: sensor in N and N·m (``--wrench-scale``); None: found from the readings against the
    #: predicted load (:mod:`ftlog.detect.convention`)
    wrench_scale: tuple[float, float] | None = None
    #: what the wrench topic carries (``--wrench-kind``): ``measured``, a sensor's raw
    #: reading (the robot's own load predicted and taken out), or ``external``, an arm's
    #: estimate of the external wrench alone (Franka's ``F_ext``, a UR e-series' ``/wrench``:
    #: no prediction; bias tracking, detection and localization as for a reading)
    wrench_kind: str = "measured"
    #: where the wrench's frame is in the ``sensor_frame`` link, (x, y, z, roll, pitch,
    #: yaw) in m and rad (``--sensor-pose``), for a frame neither the URDF nor TF knows
    sensor_pose: tuple[float, float, float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.wrench_scale is not None:  # (a list, from JSON)
            f, m = self.wrench_scale
            self.wrench_scale = (float(f), float(m))
        if self.sensor_pose is not None:  # (a list, from JSON)
            x, y, z, r, p, w = (float(v) for v in self.sensor_pose)
            self.sensor_pose = (x, y, z, r, p, w)
        if self.sensor_frame:  # ``/ft_sensor`` names the link ``ft_sensor``, as in TF
            self.sensor_frame = self.sensor_frame.lstrip("/") or None


def from_settings(data: Mapping[str, Any]) -> AnalyzeOptions:
    """The options of :func:`ftlog.option_schema.settings`' plain data (the missing at
    their defaults)."""
    from ftlog.dynamics.resources import description_file
    from ftlog.option_schema import location

    s = dict(data)
    urdf = s.pop("urdf", None)
    packages = [location(str(p)) for p in s.pop("package_paths", [])]
    return AnalyzeOptions(
        # a URL's copied (the parsers read files)
        urdf=description_file(urdf, packages) if urdf else None,
        package_paths=packages,
        detection=DetectionSettings(**s.pop("detection", {})),
        **s,
    )


def analyze_options(values: Mapping[str, Any], names: Sequence[str] = NAMES) -> AnalyzeOptions:
    """The options of ``ftlog analyze``'s arguments, or the API's keywords, by keyword
    (``bias``, ``fixed_joint``: see :mod:`ftlog.option_schema`; the missing at their
    defaults): the one way from either to :class:`AnalyzeOptions`.

    Raises
    ------
    AnalysisError
        For an option not of ``names``, or a value its flag would refuse.
    """
    return from_settings(settings(values, names))
