"""What an analysis of one session holds: the events with their localizations, the
time series the exporters write, and the session-level choices made."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.evidence import EvidenceSettings
from ftlog.contact.localize import (
    Localization,
)
from ftlog.contact.surface import Surfaces
from ftlog.detect.clock import (
    ClockOffset,
)
from ftlog.detect.compensate import BiasEstimate
from ftlog.detect.convention import (
    WrenchScale,
)
from ftlog.detect.events import Event, Thresholds
from ftlog.detect.residual import ResidualStats
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.payload import PayloadEstimate
from ftlog.dynamics.rnea import link_poses
from ftlog.io.recording import Recording
from ftlog.metrics.score import Score
from ftlog.timeline.frames import Frames

if TYPE_CHECKING:
    from ftlog.identification import Identification


__all__ = [
    "Analysis",
    "CompensationPart",
    "DetectionPart",
    "EventResult",
    "LocalizationPart",
    "RobotPart",
    "RobotSeries",
    "ScoresPart",
    "Series",
    "TimelinePart",
]

F64 = NDArray[np.float64]


@dataclass
class EventResult:
    """A detected event with its localization."""

    event_id: int
    event: Event
    t_start_ns: int
    t_end_ns: int
    t_peak_ns: int
    force: F64  # (3,) external force at the peak, sensor frame
    moment: F64  # (3,)
    loc: Localization
    touches_gap: bool

    @property
    def peak_force_n(self) -> float:
        return float(np.linalg.norm(self.force))


class RobotSeries(NamedTuple):
    """The robot over a session's frames: what the rerun recording logs of it (skeletons,
    primitives, poses; :meth:`ftlog.export.rrd.RrdStream.robot`), known once the frame
    table is built — before the contacts are detected, unless a clock offset found later
    builds the table again (the :class:`Series` then carries other frames)."""

    frames: Frames
    model: RobotModel
    recording_id: str

    def same_poses(self, other: RobotSeries) -> bool:
        """Whether ``other`` poses the same robot at the same frames (the same arrays)."""
        a, b = self.frames, other.frames
        return (
            a.t_ns is b.t_ns
            and a.q is b.q
            and a.valid is b.valid
            and self.model.urdf is other.model.urdf
            and list(self.model.link_body()) == list(other.model.link_body())
        )


class Series(NamedTuple):
    """What a session's time series are, final once its contacts are detected (before they
    are localized): what the rerun recording logs of them (:class:`ftlog.export.rrd.
    RrdStream`). Shapes as in :class:`Analysis`; ``windows_ns``: each event's
    ``[start, end)``."""

    frames: Frames
    predicted: F64
    external: F64
    magnitude: F64
    thresholds: Thresholds
    held_magnitude: F64 | None
    windows_ns: list[tuple[int, int]]
    model: RobotModel
    recording_id: str  # the recording's file name without its suffix

    def robot(self) -> RobotSeries:
        return RobotSeries(self.frames, self.model, self.recording_id)


@dataclass
class RobotPart:
    """The robot the analysis compensated with, and where it came from.

    Attributes
    ----------
    model : the model used (the URDF's, with a tool, or identified on the session)
    urdf_source : where the URDF came from (a file, the recorded ``/robot_description``)
    identification : the robot identified on the session, when it was
    tool : the tool's mass and centre estimated from the session, when it was
    note : what the default analysis did about the model (identified it or not, and why)
    excess_x : the collision-free residual over the sensor's own noise with the model used
        (NaN: not known; an external estimate has none)
    wrench_scale : the factors the recorded force and moment were taken with
        (:mod:`ftlog.detect.convention`)
    predicted_noise : RMS |F| (N) and |M| (N·m) the acceleration estimates' predicted errors
        cause
    surfaces : the links' shapes the localization used (meshes read through the package
        paths)
    """

    model: RobotModel
    urdf_source: str
    identification: Identification | None = None
    tool: PayloadEstimate | None = None
    note: str | None = None
    excess_x: float = float("nan")
    wrench_scale: WrenchScale = field(default_factory=WrenchScale)
    predicted_noise: tuple[float, float] | None = None
    surfaces: Surfaces | None = None


@dataclass
class TimelinePart:
    """The session's frames on the wrench's clock.

    Attributes
    ----------
    frames : the frame table (N frames; a long session's holds the rows the viewer shows,
        see :func:`ftlog.engine.view.view_rows`)
    clock : the joints' clock against the wrench's
    joint_shift_ns : how far the joint stamps were moved back onto the wrench clock, ns
    n_frames, n_valid : frames in the session, and with a joint state
    block_s : the blocks' length, s, when analyzed in blocks (:mod:`ftlog.engine.run`)
    head_s : and the head, s, the model, the clock offset and the filters were chosen on
    head_from_s : where the head begins, s after the session's start (past a still start)
    """

    frames: Frames
    clock: ClockOffset | None = None
    joint_shift_ns: int = 0
    n_frames: int = -1
    n_valid: int = -1
    block_s: float | None = None
    head_s: float | None = None
    head_from_s: float = 0.0

    def head_text(self) -> str:
        """Where the session-level choices come from, for the report and the CLI."""
        if self.head_from_s <= 0:
            return f"the first {self.head_s or 0:g} s"
        return (
            f"{self.head_s or 0:g} s from {self.head_from_s:.1f} s on (the robot was still before)"
        )


@dataclass
class CompensationPart:
    """The sensor compensated for the robot's own load, on the frames of the timeline.

    Attributes
    ----------
    predicted : (N, 6) the sensor wrench the robot's own load makes, sensor frame
    external : (N, 6) measured − predicted − tare: the external wrench, sensor frame
    bias : the tare
    residual : the external wrench's RMS over the collision-free frames
    """

    predicted: F64
    external: F64
    bias: BiasEstimate
    residual: ResidualStats


@dataclass
class DetectionPart:
    """The contacts' signal and the levels they were detected with.

    Attributes
    ----------
    thresholds : the detection's levels and the noise they came from
    magnitude : (N,) smoothed |F_ext|
    in_contact : (N,) frames inside an event
    held_magnitude : (N,) |F_ext| averaged over the sustained scale (the held contacts'
        signal)
    """

    thresholds: Thresholds
    magnitude: F64
    in_contact: NDArray[np.bool_]
    held_magnitude: F64 | None = None


@dataclass
class LocalizationPart:
    """The events with their contact points.

    Attributes
    ----------
    events : each detected event, its peak wrench and localization
    evidence : the evidence the localization used in the end (shape tolerances after the
        session's own check)
    note : advice on the localization (:func:`~ftlog.engine.localize.exact_shape_hint`), not
        a problem of the data
    """

    events: list[EventResult]
    evidence: EvidenceSettings | None = None
    note: str | None = None


@dataclass
class ScoresPart:
    """The events against the session's ground truth, when it has some."""

    truth: dict[str, Any] | None = None
    score: Score | None = None


@dataclass
class Analysis:
    """Everything an exporter needs about one analyzed session, in parts: the robot, the
    timeline, the compensation, the detection, the localization and the scores; with the
    recording, the warnings and the seconds each stage took."""

    recording: Recording
    robot: RobotPart
    timeline: TimelinePart
    compensation: CompensationPart
    detection: DetectionPart
    localization: LocalizationPart
    scores: ScoresPart
    warnings: list[str]
    timings_s: dict[str, float]

    def point_at(self, ev: EventResult, t_ns: int) -> F64:
        """The event's contact point in the sensor frame at time ``t_ns`` (its link moves)."""
        if not ev.loc.localized or ev.loc.link is None:
            return np.full(3, np.nan)
        frames = self.timeline.frames
        k = int(np.clip(np.searchsorted(frames.t_ns, t_ns), 0, len(frames.t_ns) - 1))
        q = frames.q[[k]]
        if not np.isfinite(q).all():
            return np.full(3, np.nan)
        r, t = link_poses(self.robot.model, q, [ev.loc.link])[ev.loc.link]
        return r[0] @ ev.loc.p_link + t[0]  # type: ignore[no-any-return]
