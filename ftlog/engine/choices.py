"""The session-level choices, made on a session held whole (or a long session's head): the
robot's model and the recording in its terms, the frame table, the wrench's convention, the
model identified on the session (asked for, or by default when the URDF's leaves more than
the sensor's noise), the joints' clock against the wrench's, the tool's mass, the
compensation that follows from them, and the checks that become warnings.

:func:`decide` runs them in order, each a method of :class:`_Deciding` named for its stage;
what they settle is a :class:`Decided`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.localize import nothing_beyond
from ftlog.detect.clock import (
    COARSE_STEP_S,
    ClockOffset,
    coarse_offset,
    estimate_offset,
    significant,
)
from ftlog.detect.compensate import BiasEstimate, at_rest
from ftlog.detect.convention import (
    WrenchScale,
    ambiguity_warning,
    describe,
    fit_convention,
    fit_mount,
    mount_warning,
    usable,
)
from ftlog.detect.events import median_period_s, near_events, window_ns
from ftlog.detect.passes import Compensation, PassSettings, Residual, compensate
from ftlog.detect.residual import model_excess
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.payload import PayloadEstimate, estimate_payload, tool_only, with_payload
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.engine.checks import (
    FAR_EXCESS,
    far_residual,
    floored_excess,
    massless_warning,
    unit_checks,
)
from ftlog.engine.result import RobotSeries, Series
from ftlog.engine.view import frame_columns
from ftlog.errors import FtlogError
from ftlog.io.recording import Recording
from ftlog.options import AnalyzeOptions, Progress
from ftlog.robot import scaled, session_model
from ftlog.rows import finite_rows
from ftlog.timeline.frames import Frames, build_frames
from ftlog.timeline.store import MemoryStore

if TYPE_CHECKING:
    from ftlog.identification import Identification

__all__ = [
    "AUTO_IDENTIFY_FRAMES",
    "IDENTIFY_EXCESS",
    "IDENTIFY_GAIN",
    "Decided",
    "Hooks",
    "Progress",
    "decide",
    "identified_of",
    "in_memory",
    "pass_settings",
]

F64 = NDArray[np.float64]

#: the default identifies the robot when the collision-free residual is this many times the
#: sensor's white noise, and keeps the identified model when it brings that excess (the
#: larger of force's and moment's) below ``IDENTIFY_GAIN`` of the nominal's
IDENTIFY_EXCESS = 3.0
IDENTIFY_GAIN = 0.8
#: frames the default's identification uses (evenly spread; ``--identify``: 60 000)
AUTO_IDENTIFY_FRAMES = 20_000


@dataclass(frozen=True)
class Hooks:
    """Callbacks that let a caller write outputs while the analysis goes on.

    Attributes
    ----------
    table_ready : called with the frame table's columns (:func:`~ftlog.engine.view.
        frame_columns`) as soon as they are final (after detection, before localization;
        again when a later check changes them)
    series_ready : called with the :class:`~ftlog.engine.result.Series` at the same moment
    robot_ready : called with the :class:`~ftlog.engine.result.RobotSeries` once the frame
        table is built and the dynamics predicted (the table may be built again later)
    """

    table_ready: Callable[[dict[str, NDArray[np.generic]]], None] | None = None
    series_ready: Callable[[Series], None] | None = None
    robot_ready: Callable[[RobotSeries], None] | None = None


@dataclass
class Decided:
    """What a session held whole (or a long session's head) settles.

    Attributes
    ----------
    recording : the recording in the URDF's terms (its joints' stamps on the wrench clock;
        the per-message joint arrays let go)
    model : the robot model used (the URDF's, with a tool, or identified)
    frames : the frame table; ``predicted`` (N, 6) its predicted sensor wrench
    compensation : the tare, events and levels on it
    joint_shift_ns : how far the joints' stamps were moved back onto the wrench clock
    model_excess_x : the collision-free residual over the sensor's own noise with the
        model used (NaN: an external estimate, which has none)
    warnings : the data's and the model's, in the order they were found
    timings : seconds per stage so far
    held : whether the passes may take the session as held (off while a tool the URDF
        gives no mass could not be weighed)
    """

    recording: Recording
    model: RobotModel
    urdf_source: str
    frames: Frames
    predicted: F64
    compensation: Compensation
    identification: Identification | None
    tool: PayloadEstimate | None
    clock: ClockOffset
    wrench_scale: WrenchScale
    model_note: str | None
    model_excess_x: float
    joint_shift_ns: int
    warnings: list[str]
    timings: dict[str, float]
    #: whether the passes may take the session as held (the blocks' passes do alike)
    held: bool = True


def pass_settings(opts: AnalyzeOptions, held: bool = True) -> PassSettings:
    """What the compensation's passes take of the options (``held``: see
    :attr:`~ftlog.detect.passes.PassSettings.held`)."""
    return PassSettings(
        opts.bias_window_s, opts.bias_mode, opts.detection, opts.free_margin_s, held
    )


def identified_of(ident: Identification | None) -> Callable[[Any], BiasEstimate] | None:
    """The identified bias and drift as a tare for stamps, when the robot was identified."""
    if ident is None:
        return None
    from ftlog.identification import identified_bias

    return lambda t: identified_bias(ident, t)


def in_memory(frames: Frames, pred: F64) -> Residual:
    """A session's frames and their prediction (N, 6) held whole, for the passes."""
    t = frames.t_ns
    store = MemoryStore(
        t,
        {
            "wrench": frames.wrench,
            "pred": pred,
            "rest": at_rest(frames.dq, frames.ddq, frames.valid),
        },
    )
    ok = frames.valid & finite_rows(frames.wrench - pred)
    return Residual(store, frames.valid, ok, int(t[0]) if len(t) else 0, median_period_s(t))


def decide(
    rec: Recording,
    name: str,
    opts: AnalyzeOptions,
    say: Progress,
    hooks: Hooks | None = None,
    read_s: float = 0.0,
) -> Decided:
    """The session-level choices on ``rec`` held whole (``name``: the session's, for the
    identification's report), in the order each needs the ones before."""
    d = _Deciding(rec, name, opts, say, hooks or Hooks(), time.perf_counter() - read_s)
    d.model()  # normalize → model
    d.frame_table()  # frames, on the wrench clock
    d.dynamics()  # the robot's own load predicted
    d.convention()  # the wrench's sign, units and mount
    d.identify_asked()  # --identify
    d.coarse_clock()  # clocks seconds apart
    d.tare_and_detect()  # compensate → detect
    d.tool_mass()  # a tool the URDF gives no mass
    d.show()
    d.fine_clock()  # the joints' clock against the wrench's
    d.identify_by_default()  # when the URDF's model leaves more than the noise
    d.checks()
    d.show_again()
    return d.decided()


@dataclass
class _Deciding:
    """The state the stages of :func:`decide` pass on, one method a stage."""

    rec: Recording
    name: str
    opts: AnalyzeOptions
    say: Progress
    hooks: Hooks
    t0: float
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: the frame table's own warnings: replaced when the clock is corrected
    frame_warnings: list[str] = field(default_factory=list)
    shift_ns: int = 0
    robot: RobotModel = field(init=False)
    urdf_source: str = ""
    frames: Frames = field(init=False)
    pred: F64 = field(init=False)
    comp: Compensation = field(init=False)
    ident: Identification | None = None
    tool: PayloadEstimate | None = None
    #: whether the last compensation could take the session as held (off while a tool the
    #: URDF gives no mass is to be weighed: :attr:`~ftlog.detect.passes.PassSettings.held`)
    held: bool = True
    scale: WrenchScale = field(default_factory=WrenchScale)
    clock: ClockOffset = field(default_factory=lambda: ClockOffset(0.0, 0.0, False, "none"))
    coarse: float = 0.0
    model_note: str | None = None
    #: (compensation, excess, force RMS, moment RMS) of the nominal model, once measured
    seen: tuple[Compensation, float, float, float] | None = None
    excess_now: float = float("nan")
    shown: Compensation | None = None  # what the hooks were given
    t_detect: float = 0.0

    def model(self) -> None:
        """The robot's model, and the recording normalized to it."""
        rec = self.rec
        self.robot, self.urdf_source, rec = session_model(rec, self.opts)
        beyond = nothing_beyond(self.robot)
        if beyond is not None and beyond not in rec.notes:
            rec.notes.append(beyond)
        self.warnings = list(rec.warnings)
        extra = sorted(rec.joints.name_set() - set(self.robot.joint_names))
        if extra:
            self.warnings.append(
                f"{rec.joints.topic}: joints not in the URDF are ignored: {', '.join(extra[:6])}"
            )
        if self.opts.time_offset_s is not None:  # the user's: the joints' clock runs ahead
            self.shift_ns = round(self.opts.time_offset_s * 1e9)
        self.rec = rec

    def shifted(self) -> Recording:
        """The recording with the joints' stamps moved back by ``shift_ns`` (new stamps)."""
        if not self.shift_ns:
            return self.rec
        j = self.rec.joints
        return replace(self.rec, joints=replace(j, t_ns=j.t_ns - self.shift_ns))

    def _frames(self) -> Frames:
        self.frame_warnings.clear()
        opts = self.opts
        return build_frames(
            self.rec.wrench,
            self.rec.joints,
            self.robot.joint_names,
            opts.gap_periods,
            opts.accel_window_s,
            self.frame_warnings,
            fixed=opts.fixed_joints,
            joint_shift_ns=self.shift_ns,
        )

    def frame_table(self) -> None:
        """The joint states put on the wrench's clock, with their accelerations."""
        self.frames = self._frames()
        self.timings["read"] = time.perf_counter() - self.t0

    def _predict(self) -> F64:
        f = self.frames
        return sensor_wrench(self.robot, f.q, f.dq, f.ddq)  # NaN where not valid

    def dynamics(self) -> None:
        """The sensor wrench the robot's own load makes (N, 6)."""
        self.say(f"dynamics on {len(self.frames.t_ns)} frames")
        t1 = time.perf_counter()
        self.pred = self._predict()
        self.timings["dynamics"] = time.perf_counter() - t1
        if self.hooks.robot_ready is not None:  # (the analysis runs on one thread a while)
            self.hooks.robot_ready(RobotSeries(self.frames, self.robot, Path(self.rec.path).stem))

    def convention(self) -> None:
        """The factors that make the readings the robot's wrench in N and N·m (given, or
        found from the readings against the predicted load), and the sensor's mount."""
        opts, frames, pred = self.opts, self.frames, self.pred
        if opts.wrench_scale is not None:
            scale = WrenchScale(*opts.wrench_scale)
            self.scale = replace(scale, source="given") if scale.applied else scale
            return
        if self.robot.external:
            return
        fit_rows = usable(frames.wrench, pred, frames.valid)
        scale = fit_convention(frames.wrench, pred, fit_rows)
        unsure = ambiguity_warning(scale)
        if unsure is not None:
            self.warnings.append(unsure)
        # a sensor turned against its URDF frame (on every frame, the URDF's model: a fit
        # of medians, which contacts do not move)
        mount = mount_warning(
            fit_mount(frames.t_ns, frames.wrench, pred, fit_rows), self.robot.sensor
        )
        if mount is not None:
            self.warnings.append(mount)
        if scale.applied:
            self.rec = replace(
                self.rec, wrench=scaled(self.rec.wrench, (scale.force, scale.moment))
            )
            self.frames = replace(frames, wrench=self.rec.wrench.wrench)
            self.warnings.append(describe(scale))
        self.scale = scale

    def _identify(self, base: RobotModel, max_frames: int | None = None) -> Identification:
        from ftlog.identification import IdentifySettings, identification_frames, identify_frames

        opts = self.opts
        t_id = time.perf_counter()
        self.say("identifying the robot on the session itself")
        settings = IdentifySettings(detection=opts.detection, free_margin_s=opts.free_margin_s)
        if max_frames is not None:
            settings = replace(settings, max_frames=max_frames)
        id_frames = identification_frames(
            self.shifted(), base, opts.gap_periods, settings, opts.fixed_joints, max_frames
        )
        out = identify_frames(base, [id_frames], [self.name], settings, self.say)
        self.timings["identify"] = time.perf_counter() - t_id
        return out

    def _take_identified(self, ident: Identification) -> None:
        self.ident, self.robot = ident, ident.model
        self.warnings.extend(ident.warnings)
        self.rec.notes.extend(n for n in ident.notes if n not in self.rec.notes)

    def identify_asked(self) -> None:
        """``--identify``: the model identified on the readings as the convention has them."""
        if self.opts.identify:
            self._take_identified(self._identify(self.robot))
            self.pred = self._predict()

    def _compensate(self, pred: F64, ident: Identification | None) -> Compensation:
        self.held = not self._weighs_tool()
        settings = pass_settings(self.opts, held=self.held)
        return compensate(in_memory(self.frames, pred), settings, identified_of(ident))

    def _shift_joints(self, delta_s: float) -> None:
        """The joints' stamps moved back by ``delta_s`` (their clock ran that far ahead):
        the frame table and the prediction (of the model as it is then) again."""
        self.shift_ns += round(delta_s * 1e9)
        self.frames = self._frames()
        self.pred = self._predict()

    def coarse_clock(self) -> None:
        """Clocks apart by up to seconds, found from the free motion's wrench."""
        self.t_detect = time.perf_counter()
        if self.opts.time_offset_s is None and not self.robot.external:
            f = self.frames
            found = coarse_offset(f.t_ns, f.wrench, self.pred, f.valid)
            if found is not None:
                self.coarse = found
                self.say(f"the joints' clock runs about {found * 1e3:.0f} ms ahead: correcting")
                self._shift_joints(found)

    def tare_and_detect(self) -> None:
        """The compensation: the tare and the contacts detected."""
        self.comp = self._compensate(self.pred, self.ident)

    def tool_mass(self) -> None:
        """A tool the URDF gives no mass: its weight from the poses the session visits (the
        contacts found change once it is known: refit)."""
        if not self._weighs_tool():
            return
        f, model = self.frames, self.robot
        nominal, raw = model, f.wrench - self.pred
        tool = None
        for _ in range(3):
            est = estimate_payload(
                nominal, f.t_ns, f.q, f.dq, f.ddq, raw, self.comp.free, self.comp.sigma
            )
            if est is None or not est.applied:
                tool = tool or est
                break
            done = tool is not None and abs(est.mass_kg - tool.mass_kg) < 0.2 * est.mass_sigma_kg
            tool = est
            self.robot = with_payload(nominal, tool)
            self.pred = self._predict()
            if done:  # weighed: from here on the passes may take a session as held
                self.tool = tool
            self.tare_and_detect()
            if done:
                break
        self.tool = tool
        if not self.held and not self._weighs_tool():  # weighed after its last tare
            self.tare_and_detect()

    def _weighs_tool(self) -> bool:
        """Whether a tool the URDF gives no mass is to be weighed on the session (and is
        not yet)."""
        opts, model = self.opts, self.robot
        return (
            self.tool is None
            and opts.payload is None
            and opts.tool_estimate
            and self.ident is None
            and not model.external
            and tool_only(model)
        )

    def show(self) -> None:
        """The frame table and the series to the hooks: from here on they are written
        while the checks run and the contacts are localized (given again when a check
        changes them: a clock offset, a model identified on the session)."""
        c, fr = self.comp, self.frames
        self.shown = c
        n = len(fr.t_ns)
        if self.hooks.table_ready is not None:
            self.hooks.table_ready(frame_columns(fr, self.pred, c.ext, near_events(c.events, n, 0)))
        if self.hooks.series_ready is not None:
            windows = [window_ns(fr.t_ns, e.start, e.end) for e in c.events]
            stem = Path(self.rec.path).stem
            self.hooks.series_ready(
                Series(fr, self.pred, c.ext, c.mag, c.thresholds, c.held, windows, self.robot, stem)
            )

    def fine_clock(self) -> None:
        """The joints' clock against the wrench's, from the free motion: first-order
        estimates, a few rounds converging on a large offset."""
        opts = self.opts
        if opts.time_offset_s is not None:
            self.clock = ClockOffset(opts.time_offset_s, 0.0, True, "given")
            return
        if self.robot.external:  # (an external estimate has no prediction to time it by)
            return
        total = self.coarse
        if total:
            self.clock = ClockOffset(total, COARSE_STEP_S, True, "estimated")
        for _ in range(3):
            c = self.comp
            est = estimate_offset(self.frames.t_ns, self.pred, c.ext, c.free, c.sigma)
            if est is None:
                break
            delta, sd = est
            if not significant(delta, sd):
                self.clock = ClockOffset(total + delta, sd, total != 0.0, "estimated")
                break
            total += delta
            self.clock = ClockOffset(total, sd, True, "estimated")
            self.say(f"correcting a clock offset of {total * 1e3:.2f} ms")
            self._shift_joints(delta)
            self.tare_and_detect()
            if abs(delta) < 0.05 * abs(total):
                break

    def identify_by_default(self) -> None:
        """The default: identify when the nominal model leaves more than the sensor's noise,
        and keep what lowers it."""
        if self.opts.identify is not None or self.ident is not None or self.robot.external:
            return
        comp = self.comp
        excess, f_rms, f_floor, m_rms, m_floor = floored_excess(comp.ext, comp.free)
        self.seen = (comp, excess, f_rms, m_rms)
        trial = None
        if excess > IDENTIFY_EXCESS:
            try:
                trial = self._identify(self.robot, AUTO_IDENTIFY_FRAMES)
            except (FtlogError, np.linalg.LinAlgError) as exc:  # optional: keep the URDF's
                self.model_note = f"identification on the session failed ({exc}); the URDF's kept"
        if trial is None:
            return
        f = self.frames
        t_pred = sensor_wrench(trial.model, f.q, f.dq, f.ddq)
        t_comp = self._compensate(t_pred, trial)
        f2, _, m2, _ = model_excess(t_comp.ext, t_comp.free)
        before = f"{f_rms:.3g} N / {m_rms:.3g} N·m"
        after = max(f2 / f_floor, m2 / m_floor)
        if after < IDENTIFY_GAIN * excess:
            self._take_identified(trial)
            self.pred, self.comp = t_pred, t_comp
            self.model_note = (
                f"the URDF's model left a collision-free residual of {before} "
                f"({excess:.1f}× the sensor's noise): identified the robot on the session, "
                f"residual now {f2:.3g} N / {m2:.3g} N·m ({after:.1f}×; --no-identify to "
                "keep the URDF's)"
            )
        else:
            self.model_note = (
                f"the URDF's model leaves a collision-free residual of {before} "
                f"({excess:.1f}× the sensor's noise); identification on the session did not "
                f"lower it ({f2:.3g} N / {m2:.3g} N·m: the motion does not excite the "
                "parameters, or the error is not the model's), so the URDF's is kept and "
                "the points are less sure by about that residual over the contact force"
            )

    def checks(self) -> None:
        """What the model in use leaves unexplained, a model without masses, the tare's
        notes and the readings' units: warnings."""
        comp, model = self.comp, self.robot
        if not model.external:  # with the model kept (measured above when it is the nominal)
            if self.seen is not None and self.seen[0] is comp:
                _, self.excess_now, f_rms, m_rms = self.seen
            else:
                self.excess_now, f_rms, _, m_rms, _ = floored_excess(comp.ext, comp.free)
            if self.excess_now > FAR_EXCESS:
                self.warnings.append(far_residual(self.excess_now, f_rms, m_rms, comp.thresholds))
        self.warnings.extend(self.frame_warnings)
        # the joint samples now live on the wrench clock; their per-message arrays go
        rec = self.shifted()
        rec.joints = replace(rec.joints, position=rec.joints.position[:0])
        rec.joints.velocity = rec.joints.velocity[:0]
        self.rec = rec
        missing = massless_warning(model)
        if missing is not None:
            self.warnings.append(missing)
        self.warnings.extend(comp.bias.notes)
        if not model.external:  # (the readings' units against the predicted load)
            self.warnings.extend(unit_checks(model, self.frames, self.pred, comp.free))
        self.timings["detect"] = time.perf_counter() - self.t_detect

    def show_again(self) -> None:
        """The hooks given the final compensation, when a check changed it."""
        if self.comp is not self.shown:
            self.show()

    def decided(self) -> Decided:
        return Decided(
            recording=self.rec,
            model=self.robot,
            urdf_source=self.urdf_source,
            frames=self.frames,
            predicted=self.pred,
            compensation=self.comp,
            identification=self.ident,
            tool=self.tool,
            clock=self.clock,
            wrench_scale=self.scale,
            model_note=self.model_note,
            model_excess_x=self.excess_now,
            joint_shift_ns=self.shift_ns,
            warnings=self.warnings,
            timings=self.timings,
            held=self.held,
        )
