"""``analyze``: one session, end to end, as a short list of named stages.

read → normalize → model → frames → compensate → detect (:func:`ftlog.engine.choices.
decide`, on the session held whole) → localize → score; the exporters then write what the
:class:`~ftlog.engine.result.Analysis` holds. A session too long to hold whole goes through
the same stages in blocks (:func:`ftlog.engine.run.analyze_blocks`): the choices on its
head, the compensation, detection and localization over the blocks on disk.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from ftlog.contact.surface import Surfaces
from ftlog.detect.events import near_events
from ftlog.dynamics.model import RobotModel
from ftlog.engine.checks import check_options, predicted_accel_noise
from ftlog.engine.choices import Decided, Hooks, Progress, decide
from ftlog.engine.localize import (
    FORK_EVENTS_WHOLE,
    EventWindow,
    exact_shape_hint,
    localize_all,
    surfaces_of,
)
from ftlog.engine.result import (
    Analysis,
    CompensationPart,
    DetectionPart,
    LocalizationPart,
    RobotPart,
    ScoresPart,
    TimelinePart,
)
from ftlog.io.recording import Recording

if TYPE_CHECKING:
    from ftlog.identification import Identification
from ftlog.io.session import Paths, read_session, session_paths
from ftlog.metrics.score import load_truth, score
from ftlog.options import AnalyzeOptions
from ftlog.robot import wrench_chooser

__all__ = [
    "analyze",
    "analyze_recording",
    "localize_whole",
    "robot_part",
    "score_events",
]


def analyze(
    path: Paths,
    opts: AnalyzeOptions | None = None,
    progress: Progress | None = None,
    hooks: Hooks | None = None,
) -> Analysis:
    """Analyze one session held whole in memory.

    Parameters
    ----------
    path : the session: a recording (MCAP, ROS 1 bag, ROS 2 bag folder), several files of
        one session (or a folder of them), merged by time
    opts : AnalyzeOptions
    progress : callable, optional
        Called with a short line at each stage (the CLI prints it on stderr).
    hooks : Hooks, optional
        Called with the frame table, the series and the robot as soon as each is final, so
        that a caller can write them while the analysis goes on.
    """
    opts = opts or AnalyzeOptions()
    check_options(opts)
    say = progress or (lambda _msg: None)
    say(f"reading {path}")
    t0 = time.perf_counter()
    return analyze_recording(  # (the recording is held by the analysis alone: see there)
        read_session(path, opts.wrench_topic, opts.joints_topic, say, wrench_chooser(opts)),
        session_paths(path)[0].stem,
        opts,
        progress,
        hooks,
        time.perf_counter() - t0,
    )


def analyze_recording(
    rec: Recording,
    name: str,
    opts: AnalyzeOptions | None = None,
    progress: Progress | None = None,
    hooks: Hooks | None = None,
    read_s: float = 0.0,
) -> Analysis:
    """:func:`analyze` on a recording already read (``name``: the session's, for reports;
    ``read_s``: the seconds its reading took)."""
    opts = opts or AnalyzeOptions()
    check_options(opts)
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter() - read_s
    d = decide(rec, name, opts, say, hooks, read_s)  # normalize → … → detect
    analysis = localize_whole(d, opts, say)
    score_events(analysis)
    analysis.timings_s["total"] = time.perf_counter() - t0
    return analysis


def localize_whole(d: Decided, opts: AnalyzeOptions, say: Progress) -> Analysis:
    """The localization stage on a session held whole: every event's frames are the
    session's."""
    comp, frames, model = d.compensation, d.frames, d.model
    n = len(frames.t_ns)
    stats, sigma = comp.noise
    say(f"localizing {len(comp.events)} events")
    t3 = time.perf_counter()
    surfaces = surfaces_of(model, opts)
    ext = comp.ext
    whole = EventWindow(0, frames.t_ns, frames.q, ext, comp.ok, comp.free, frames.valid)
    warnings = d.warnings
    results, ev_settings = localize_all(
        comp.events,
        lambda _e: whole,
        model,
        opts,
        sigma,
        surfaces,
        comp.thresholds,
        warnings,
        FORK_EVENTS_WHOLE,
    )
    d.timings["localize"] = time.perf_counter() - t3
    return Analysis(
        recording=d.recording,
        robot=robot_part(d, model, d.identification, d.model_note, surfaces),
        timeline=TimelinePart(
            frames=frames,
            clock=d.clock,
            joint_shift_ns=d.joint_shift_ns,
            n_frames=n,
            n_valid=int(frames.valid.sum()),
        ),
        compensation=CompensationPart(
            predicted=d.predicted, external=ext, bias=comp.bias, residual=stats
        ),
        detection=DetectionPart(
            thresholds=comp.thresholds,
            magnitude=comp.mag,
            in_contact=near_events(comp.events, n, 0),
            held_magnitude=comp.held,
        ),
        localization=LocalizationPart(
            events=results,
            evidence=ev_settings,
            note=exact_shape_hint(results, surfaces, ev_settings),
        ),
        scores=ScoresPart(truth=load_truth(d.recording.metadata)),
        warnings=warnings,
        timings_s=d.timings,
    )


def robot_part(
    d: Decided,
    model: RobotModel,
    identification: Identification | None,
    note: str | None,
    surfaces: Surfaces,
) -> RobotPart:
    """The robot part of an analysis: what ``d`` decided, with the ``model`` used, its
    ``identification`` and the ``note`` on it (a long session's, identified again on
    windows spread over it, differ from its head's)."""
    return RobotPart(
        model=model,
        urdf_source=d.urdf_source,
        identification=identification,
        tool=d.tool,
        note=note,
        excess_x=d.model_excess_x,
        wrench_scale=d.wrench_scale,
        predicted_noise=predicted_accel_noise(d.model, d.frames),
        surfaces=surfaces,
    )


def score_events(analysis: Analysis) -> None:
    """Score the analysis' events against its ground truth, when it has some (sets
    ``analysis.score``)."""
    if analysis.scores.truth is None:
        return
    rows = [
        {
            "event_id": r.event_id,
            "t_start_ns": r.t_start_ns,
            "t_end_ns": r.t_end_ns,
            "link": r.loc.link,
            "force": r.force,
            "p_at": (lambda t, r=r: analysis.point_at(r, t)),
        }
        for r in analysis.localization.events
    ]
    analysis.scores.score = score(analysis.scores.truth, rows)
