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
    "EventResult",
    "RobotSeries",
    "Series",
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
class Analysis:
    """Everything an exporter needs about one analyzed session."""

    recording: Recording
    model: RobotModel
    urdf_source: str
    frames: Frames
    predicted: F64  # (N, 6)
    external: F64  # (N, 6)
    bias: BiasEstimate
    thresholds: Thresholds
    magnitude: F64  # (N,) smoothed |F_ext|
    in_contact: NDArray[np.bool_]  # (N,)
    events: list[EventResult]
    residual: ResidualStats
    warnings: list[str]
    truth: dict[str, Any] | None
    score: Score | None
    timings_s: dict[str, float]
    identification: Identification | None = None
    #: RMS |F| (N) and |M| (N·m) the acceleration estimates' predicted errors cause
    predicted_noise: tuple[float, float] | None = None
    tool: PayloadEstimate | None = None  # the tool's mass from the session
    clock: ClockOffset | None = None  # the joints' clock against the wrench's
    #: what the default analysis did about the model (identified it or not, and why)
    model_note: str | None = None
    #: the links' shapes the localization used (meshes read through the package paths)
    surfaces: Surfaces | None = None
    #: how far the joint stamps were moved back onto the wrench clock, ns
    joint_shift_ns: int = 0
    #: the evidence the localization used in the end (shape tolerances after the check)
    evidence: EvidenceSettings | None = None
    #: frames in the session and with a joint state (a long session's ``frames`` holds a
    #: subset: the rows the viewer shows, see :mod:`ftlog.engine`)
    n_frames: int = -1
    n_valid: int = -1
    #: the blocks' length, s, when analyzed in blocks (:mod:`ftlog.engine`)
    block_s: float | None = None
    #: and the head, s, the model, the clock offset and the filters were chosen on
    head_s: float | None = None
    #: where the head begins, s after the session's start (past a still start)
    head_from_s: float = 0.0
    #: advice on the localization (:func:`exact_shape_hint`), not a problem of the data
    localize_note: str | None = None
    #: (N,) |F_ext| averaged over the sustained scale (the held contacts' signal)
    held_magnitude: F64 | None = None
    #: the factors the recorded force and moment were taken with (:mod:`ftlog.detect.convention`)
    wrench_scale: WrenchScale = field(default_factory=WrenchScale)
    #: the collision-free residual over the sensor's own noise with the model used (NaN:
    #: not known; an external estimate has none)
    model_excess_x: float = float("nan")

    def head_text(self) -> str:
        """Where the session-level choices come from, for the report and the CLI."""
        if self.head_from_s <= 0:
            return f"the first {self.head_s or 0:g} s"
        return (
            f"{self.head_s or 0:g} s from {self.head_from_s:.1f} s on (the robot was still before)"
        )

    def point_at(self, ev: EventResult, t_ns: int) -> F64:
        """The event's contact point in the sensor frame at time ``t_ns`` (its link moves)."""
        if not ev.loc.localized or ev.loc.link is None:
            return np.full(3, np.nan)
        k = int(np.clip(np.searchsorted(self.frames.t_ns, t_ns), 0, len(self.frames.t_ns) - 1))
        q = self.frames.q[[k]]
        if not np.isfinite(q).all():
            return np.full(3, np.nan)
        r, t = link_poses(self.model, q, [ev.loc.link])[ev.loc.link]
        return r[0] @ ev.loc.p_link + t[0]  # type: ignore[no-any-return]
