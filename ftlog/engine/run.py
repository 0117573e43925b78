"""A long session analyzed in blocks: read once, frames and dynamics a block at a time onto
disk, then tare, detection, localization and statistics in passes over those blocks.

What the whole-session analysis (:func:`ftlog.engine.stages.analyze`) decides from all of the
session, the engine decides on its head (the first ``head_s`` seconds, analyzed whole; where
the robot is still there, ``head_s`` seconds from where it starts to move): the robot model
(the tool's mass, identification), the clock offset, each joint's acceleration filter and
the frame period. A robot the head had to identify is identified again, once the session is
read, on windows spread evenly over all of it (:mod:`ftlog.engine.sample`), and the stored
prediction is recomputed with that model. Everything after that is the whole-session
analysis' own arithmetic, block by block, with what crosses a block's edges carried: the
filters' margins (each block is read ``margin_s`` beyond its edges), each joint time line's
uniform grid (anchored at its segment's first sample), the rest windows, the tare's knots
and its interpolation (the session's time origin), the smoothing's halo, the hysteresis
runs, the evenly spread samples the noise figures come from (every k-th frame of the
session), and the contacts that span blocks (localized from all their frames, read back
from disk). Per frame, memory holds a byte for each of four masks; every other per-frame
column lives on disk.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.compensate import BiasEstimate, at_rest
from ftlog.detect.events import Event, median_period_s, true_runs
from ftlog.detect.passes import Residual, compensate
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.dynamics.urdf import Urdf
from ftlog.engine.checks import unit_checks
from ftlog.engine.choices import (
    AUTO_IDENTIFY_FRAMES,
    Decided,
    Progress,
    decide,
    identified_of,
    pass_settings,
)
from ftlog.engine.localize import EventWindow, exact_shape_hint, localize_all, surfaces_of
from ftlog.engine.result import (
    Analysis,
    CompensationPart,
    DetectionPart,
    EventResult,
    LocalizationPart,
    ScoresPart,
    TimelinePart,
)
from ftlog.engine.sample import SpreadSample
from ftlog.engine.source import Buffer, End, Item, Source, session_items
from ftlog.engine.stages import robot_part, score_events
from ftlog.engine.view import table_batches, view_rows
from ftlog.errors import AnalysisError, FtlogError, ReaderError
from ftlog.io.recording import JointStream, Recording, TopicInfo, WrenchStream
from ftlog.io.session import (
    Paths,
    RawSession,
    RawTopic,
    kind_of,
    session_sources,
    to_recording,
    wrench_stream,
)
from ftlog.io.tf import MAX_TF_MESSAGES, TfEdge
from ftlog.metrics.score import load_truth
from ftlog.options import AnalyzeOptions
from ftlog.robot import normalize, wrench_chooser
from ftlog.rows import finite_rows
from ftlog.storage.url import is_url, redact, stem
from ftlog.timeline.frames import FramePlan, Frames, build_frames
from ftlog.timeline.store import Store

if TYPE_CHECKING:
    from ftlog.dynamics.model import RobotModel
    from ftlog.identification import Identification

__all__ = [
    "MOTION_RANGE",
    "Blocks",
    "EngineSettings",
    "analyze_blocks",
    "block_frames",
    "moving_seconds",
]

F64 = NDArray[np.float64]

#: the head the session-level choices are made on, s
HEAD_S = 300.0
#: how far each block is read beyond its edges, s: the joint samples' clock reaches 2 s
#: (:data:`ftlog.timeline.joint_clock.ENVELOPE_S`), the longest filter window 0.6 s beyond
MARGIN_S = 3.0
#: extra log time waited for beyond a window's end (stamps lag log times), s
SLACK_S = 2.0
#: bytes of working memory per frame of a block (frames, dynamics, their temporaries)
BLOCK_BYTES_PER_FRAME = 2048


@dataclass(frozen=True)
class EngineSettings:
    """How a session is cut: block length (None: from ``memory_limit``), head and margin;
    and the spread sample a robot identified on the head is identified on again
    (``sample_s`` seconds in windows of ``sample_window_s``; 0: none)."""

    block_s: float | None = None
    head_s: float = HEAD_S
    margin_s: float = MARGIN_S
    memory_limit: int = 1 << 30
    sample_s: float = HEAD_S
    sample_window_s: float = 30.0


@dataclass
class Blocks(Residual):
    """A session's frames on disk (:class:`~ftlog.detect.passes.Residual` over a
    :class:`~ftlog.timeline.store.Store`; whether the robot is at rest too: column
    ``rest``), with two masks held in memory (a byte a frame each); once analyzed, the
    events detected (rows of the session), the tare, and the events localized."""

    events: list[Event] = field(default_factory=list)
    bias: BiasEstimate | None = None
    results: list[EventResult] = field(default_factory=list)


def _window(
    blocks: Blocks,
    bias: BiasEstimate,
    ok: NDArray[np.bool_],
    free: NDArray[np.bool_],
    e: Event,
    reach_s: float,
) -> EventWindow:
    """The frames within ``reach_s`` of an event (and one more each side), read back."""
    t = blocks.t()
    n = blocks.store.n
    lo = int(t.searchsorted(int(t[e.start]) - int(reach_s * 1e9))[0])
    hi = int(t.searchsorted(int(t[e.end - 1]) + int(reach_s * 1e9), "right")[0])
    lo, hi = max(0, min(lo, e.start - 1)), min(n, max(hi, e.end + 1))
    return EventWindow(
        lo,
        blocks.store.read("t_ns", lo, hi),
        blocks.store.read("q", lo, hi),
        blocks.external(bias, lo, hi),
        ok[lo:hi],
        free[lo:hi],
        blocks.valid[lo:hi],
    )


def block_frames(limit: int, rate_hz: float) -> float:
    """A block's length (s) for a memory limit (bytes) at a wrench rate: an eighth of the
    limit for the block's working memory, at least 5 s and at most 10 minutes."""
    frames = limit / 8 / BLOCK_BYTES_PER_FRAME
    return float(min(600.0, max(5.0, frames / max(rate_hz, 1.0))))


@dataclass
class _Reading:
    """The reading's state between blocks."""

    buffer: Buffer
    stream: Any
    raw_items: list[Item]
    counts: dict[str, TopicInfo]
    end: End | None = None

    def pull(self) -> bool:
        """Take one more item; False at the end."""
        if self.end is not None:
            return False
        x = next(self.stream)
        if isinstance(x, End):
            self.end = x
            return False
        ti = self.counts.setdefault(x.topic, TopicInfo(x.topic, x.type, 0, 0, 0))
        if len(x.log_ns):
            lo, hi = int(x.log_ns.min()), int(x.log_ns.max())
            ti.first_ns = lo if ti.count == 0 else min(ti.first_ns, lo)
            ti.last_ns = max(ti.last_ns, hi)
            ti.count += len(x.log_ns)
        if x.decoded is not None:
            self.buffer.add(x)
        elif x.topic != "/tf" or sum(len(i.log_ns) for i in self.raw_items) < MAX_TF_MESSAGES:
            self.raw_items.append(x)
        return True

    def until(self, t_ns: int, topics: list[str]) -> None:
        """Read until every one of ``topics`` has reached log time ``t_ns`` (or the end)."""
        while min((self.buffer.frontier.get(tp, -1) for tp in topics), default=-1) < t_ns:
            if not self.pull():
                return


def _slice_streams(rec: Recording, lo: int, hi: int) -> None:
    w = rec.wrench
    a, b = np.searchsorted(w.t_ns, [lo, hi])
    rec.wrench = replace(w, t_ns=w.t_ns[a:b], wrench=w.wrench[a:b])
    j = rec.joints
    a, b = np.searchsorted(j.t_ns, [lo, hi])
    rec.joints = replace(j, t_ns=j.t_ns[a:b], position=j.position[a:b], velocity=j.velocity[a:b])


def _unjointed(
    rs: RawSession,
    wt: str,
    like: Frames,
    tf: list[TfEdge],
    urdf: Urdf,
    sensor: str,
    lo: int,
    hi: int,
    notes: set[str],
    opts: AnalyzeOptions,
) -> Frames | None:
    """A block's wrench samples ``[lo, hi)`` when no joint state of it can be used (a gap
    in the joint stream longer than the block): every frame invalid, joints NaN, as the
    whole-session analysis keeps the wrench samples inside a gap. None when its wrench
    cannot be read either."""
    warns: list[str] = []
    try:
        w = wrench_stream(rs.topics[wt], warns)
        empty = JointStream("", np.zeros(0, np.int64), [], np.zeros((0, 0)), np.zeros((0, 0)))
        rec = Recording(rs.path, rs.format, [], w, empty, None, {}, warns, tf)
        rec, _ = normalize(rec, urdf, opts, {}, sensor)  # the wrench as in other blocks
    except ReaderError as exc:
        notes.add(str(exc))
        return None
    notes.update(warns)
    _slice_streams(rec, lo, hi)
    n, nj = len(rec.wrench.t_ns), len(like.joint_names)
    nan = np.full((n, nj), np.nan)
    return replace(
        like,
        t_ns=rec.wrench.t_ns,
        wrench=rec.wrench.wrench,
        q=nan,
        dq=nan.copy(),
        ddq=nan.copy(),
        valid=np.zeros(n, bool),
    )


#: a joint has moved in a second of the session when its range there is over this (rad, m)
MOTION_RANGE = 1e-3
#: the head must hold this much motion (s; at most a quarter of it) to choose the filters,
#: the clock offset and the model on
HEAD_MOTION_S = 30.0
#: a head moved past a still start begins this long before the motion (at most a tenth of
#: the head), s
HEAD_LEAD_S = 10.0
#: of the memory limit, the share the buffered recording may take while looking for motion
LOOKAHEAD_SHARE = 0.25


def moving_seconds(t_ns: NDArray[np.int64], q: F64) -> tuple[float, int | None]:
    """Seconds (whole, from the first stamp) in which any joint's range is over
    :data:`MOTION_RANGE`, and the first such second's start (None: never), for joint samples
    ``q`` (n, J) stamped ``t_ns`` (n,), sorted."""
    if len(t_ns) < 2 or q.shape[1] == 0:
        return 0.0, None
    sec = (t_ns - t_ns[0]) // 1_000_000_000
    starts = np.flatnonzero(np.r_[True, np.diff(sec) > 0])
    x = np.where(np.isfinite(q), q, np.nanmean(q, axis=0) if np.isfinite(q).any() else 0.0)
    span = np.maximum.reduceat(x, starts, axis=0) - np.minimum.reduceat(x, starts, axis=0)
    moving = (span > MOTION_RANGE).any(axis=1)
    if not moving.any():
        return 0.0, None
    return float(moving.sum()), int(t_ns[0] + sec[starts[np.argmax(moving)]] * 1_000_000_000)


def _head_with_motion(
    reading: _Reading,
    raw: Callable[[list[str] | None, int, int], RawSession],
    head_rec: Recording,
    wt: str,
    jt: str,
    first: int,
    st: EngineSettings,
) -> tuple[int, str | None]:
    """Where the head begins: at the session's start, unless the robot is still there
    (less than :data:`HEAD_MOTION_S` of motion, at most a quarter of the head): then
    :data:`HEAD_LEAD_S` before the motion first found further on, read ahead for as long as
    :data:`LOOKAHEAD_SHARE` of the memory limit holds the buffered recording. Returns the
    head's start and, when no motion was found before the memory ran out (a session
    still to its end needs none), a warning."""
    js = head_rec.joints
    need = min(HEAD_MOTION_S, 0.25 * st.head_s)
    moved, _ = moving_seconds(js.t_ns, js.position)
    if moved >= need or not len(js.t_ns):
        return first, None
    head_ns = int(st.head_s * 1e9)
    span_s = max((int(js.t_ns[-1]) - first) * 1e-9, 1e-3)
    per_s = (len(head_rec.wrench.t_ns) * 64 + js.position.size * 24 + len(js.t_ns) * 64) / span_s
    ahead_ns = int(LOOKAHEAD_SHARE * st.memory_limit / max(per_s, 1.0) * 1e9)
    lead = int(min(HEAD_LEAD_S, 0.1 * st.head_s) * 1e9)
    lo = first
    best: tuple[float, int | None] = (moved, None)
    while lo < first + ahead_ns and reading.end is None:
        lo += head_ns
        reading.until(lo + head_ns, [wt, jt])
        rs = raw([wt, jt], lo, lo + head_ns)
        if jt not in rs.topics or wt not in rs.topics:
            continue
        win = to_recording(rs, wt, jt).joints
        here, at = moving_seconds(win.t_ns, win.position)
        if at is not None and here >= need:
            return max(first, at - lead), None
        if at is not None and here > best[0]:
            best = (here, at)
    if best[1] is not None:  # the most motion found, though less than wanted
        return max(first, best[1] - lead), None
    if reading.end is not None or moved > 0:  # a still session: its own choices
        return first, None
    seen = (lo + head_ns - first) * 1e-9
    return first, (
        f"no joint moved over {MOTION_RANGE:g} rad in the first {seen:.0f} s (as far as "
        "--memory-limit lets the recording be read ahead): the filters, the clock offset and "
        "the model were chosen on a still robot"
    )


def _format(path: Source, ros1: bool) -> str:
    """A file's format as the whole analysis names it (``ros1``: ROS 1 messages)."""
    if is_url(path):
        from ftlog.io.remote import kind_at

        mcap = kind_at(str(path)) == "mcap"
    else:
        mcap = Path(path).is_file() and Path(path).suffix != ".bag"
    if mcap:
        return "mcap-ros1" if ros1 else "mcap-ros2"
    return "ros1-bag" if ros1 else "ros2-bag"


def analyze_blocks(
    path: Paths,
    opts: AnalyzeOptions | None = None,
    settings: EngineSettings | None = None,
    progress: Progress | None = None,
    table_ready: Callable[[Iterator[dict[str, NDArray[Any]]]], None] | None = None,
) -> tuple[Analysis, Blocks]:
    """Analyze one recording (an MCAP file or a bag, local or at a URL), or the several files
    of one session (merged by log time, :func:`~ftlog.engine.source.session_items`), in
    blocks: the stages of :func:`ftlog.engine.stages.analyze`, the session-level choices
    made on the head.

    Returns the analysis, whose ``frames`` hold the rows the viewer gets (every k-th row
    and all within 0.5 s of an event: :data:`~ftlog.engine.view.VIEW_POINTS`), and the
    blocks on disk (the whole frame table; :meth:`Store.close` them when written).
    ``table_ready`` is given the frame table's :func:`~ftlog.engine.view.table_batches` as
    soon as they are final, before the events are localized (they read the blocks, which
    stay open until closed).
    """
    run = _BlockRun(opts or AnalyzeOptions(), settings or EngineSettings(), progress)
    run.read_head(session_sources(path))  # read, as far as the head
    run.decide_on_head()  # normalize → model → frames → compensate → detect, on the head
    run.store = Store.create()
    try:  # the blocks are removed if the analysis fails from here on
        run.frames_in_blocks()  # frames → dynamics, a block at a time onto disk
        run.identify_again()  # a robot the head identified, on windows spread over all
        run.compensate(table_ready)  # compensate → detect, over the blocks
        run.localize()  # each event's frames read back from disk
        analysis = run.result()
        score_events(analysis)
    except BaseException:
        run.store.close()
        raise
    analysis.timings_s["total"] = time.perf_counter() - run.t0
    run.blocks.results = run.results
    return analysis, run.blocks


@dataclass
class _BlockRun:
    """The state :func:`analyze_blocks`' stages pass on, one method a stage."""

    opts: AnalyzeOptions
    st: EngineSettings
    progress: Progress | None
    t0: float = field(default_factory=time.perf_counter)
    timings: dict[str, float] = field(default_factory=dict)
    store: Store = field(init=False)
    #: the lines of the blocks' own reading (data loss, layout), each once
    notes: set[str] = field(default_factory=set)

    def say(self, msg: str) -> None:
        if self.progress is not None:
            self.progress(msg)

    def read_head(self, paths: list[Source]) -> None:
        """Read until the streams are known and the head (where the robot moves) is read."""
        st, opts = self.st, self.opts
        self.paths = paths
        # as the whole analysis names them (a URL without its user info or query)
        self.name = " + ".join(redact(str(p)) if is_url(p) else str(p) for p in paths)
        reading = self.reading = _Reading(Buffer(), iter(session_items(paths)), [], {})

        def kinds() -> set[str | None]:
            return {kind_of(lst[0].type) for lst in reading.buffer.items.values()}

        while not ({"joints"} <= kinds() and kinds() & {"wrench", "wrench_raw"}):
            if not reading.pull():
                break
        items = reading.buffer.items
        first = self.first = min((it.lo_ns for lst in items.values() for it in lst), default=0)
        head_end = first + int(st.head_s * 1e9)
        reading.until(head_end + int((st.margin_s + SLACK_S) * 1e9), list(items))
        ros1 = "ros1" in {it.encoding for lst in items.values() for it in lst}
        self.fmt = "+".join(sorted({_format(p, ros1) for p in paths}))
        self.say(
            f"reading {self.name} in blocks; {st.head_s:g} s of it decide the model and filters"
        )
        head_rec = to_recording(
            self.raw(None, first, head_end),
            opts.wrench_topic,
            opts.joints_topic,
            wrench_chooser(opts),
        )
        self.wt, self.jt = head_rec.wrench.topic, head_rec.joints.topic
        self.vt = head_rec.joints.velocity_topic  # velocities recorded apart, joined to jt's
        self.streams = [self.wt, self.jt] + ([self.vt] if self.vt else [])
        self.sensor_name = opts.sensor_frame or head_rec.wrench.frame_id
        self.tf, self.description = head_rec.tf, head_rec.robot_description
        _slice_streams(head_rec, first, head_end)
        self.start_ns = int(head_rec.wrench.t_ns[0]) if len(head_rec.wrench.t_ns) else first
        self.head_lo, self.still_note = _head_with_motion(
            reading, self.raw, head_rec, self.wt, self.jt, first, st
        )
        if self.head_lo != first:  # the robot was still: the head is where it moves
            head_end = self.head_lo + int(st.head_s * 1e9)
            reading.until(head_end + int((st.margin_s + SLACK_S) * 1e9), self.streams)
            head_rec = to_recording(
                self.raw(None, self.head_lo, head_end), self.wt, self.jt, velocities_topic=self.vt
            )
            _slice_streams(head_rec, self.head_lo, head_end)
        self.head_rec = head_rec

    def raw(self, topics: list[str] | None, lo: int, hi: int) -> RawSession:
        """The buffered messages of ``topics`` in log time ``[lo, hi)`` (None: every topic,
        the description and TF too)."""
        buffer = self.reading.buffer
        rs = buffer.raw(self.name, self.fmt, topics or list(buffer.items), lo, hi)
        if topics is None:
            for it in self.reading.raw_items:
                rt = rs.topics.setdefault(it.topic, RawTopic(it.topic, it.type, it.encoding))
                if it.batch is not None:
                    rt.batches.append(it.batch)
                rt.log_ns.append(it.log_ns)
        return rs

    def decide_on_head(self) -> None:
        """The session-level choices on the head (:func:`~ftlog.engine.choices.decide`), and
        what the blocks take of them: the wrench's convention, the joints' clock shift, each
        joint's acceleration filter and the block length."""
        opts, st = self.opts, self.st
        head = self.head = decide(self.head_rec, stem(self.paths[0]), opts, self.say)
        del self.head_rec
        if opts.wrench_scale is None:  # the head's convention, for every block
            scale = head.wrench_scale
            self.opts = replace(opts, wrench_scale=(scale.force, scale.moment))
        if self.still_note:
            head.warnings.append(self.still_note)
        self.model = head.model
        self.period_s = median_period_s(head.frames.t_ns)
        self.block_s = st.block_s or block_frames(st.memory_limit, 1.0 / self.period_s)
        f = head.frames
        self.plan = FramePlan(
            dict(f.accel.joints),
            dict(f.periods_ns),
            republished={k for k, n in f.republished.items() if n},
            retimed=set(f.retimed),
            unfollowed=set(f.unfollowed),
        )
        self.timings["head"] = time.perf_counter() - self.t0

    def frames_in_blocks(self) -> None:
        """The frame table and the predicted wrench, a block at a time onto disk, each block
        read ``margin_s`` beyond its edges; the acceleration steps and kinks each block found
        in its own time gathered; the spread sample offered each block."""
        opts, st, head, model = self.opts, self.st, self.head, self.model
        reading, streams, store = self.reading, self.streams, self.store
        valid_parts: list[NDArray[np.bool_]] = []
        ok_parts: list[NDArray[np.bool_]] = []
        m_ns, b_ns = int(st.margin_s * 1e9), int(self.block_s * 1e9)
        shift = head.joint_shift_ns
        pad = abs(shift) + int(SLACK_S * 1e9)
        a = int(head.frames.t_ns[0]) if self.head_lo == self.first else self.start_ns
        self.origin = origin = a
        moving = [j for j in model.joint_names if j not in opts.fixed_joints]
        windows = max(2, round(st.sample_s / st.sample_window_s))
        self.sample = (
            SpreadSample(origin, st.sample_window_s, windows, moving)
            if head.identification is not None and st.sample_s > 0
            else None
        )
        t_read = t_dyn = 0.0
        steps_ns: dict[str, list[NDArray[np.int64]]] = {}  # per joint: its acceleration steps
        kinks_ns: list[NDArray[np.int64]] = [np.zeros(0, np.int64)]
        carry: dict[str, tuple[int, float]] = {}  # continuous joints' turns, block to block
        self.unwrapped: dict[str, int] = {}
        self.say(f"frames and dynamics in blocks of {self.block_s:g} s")
        while True:
            t1 = time.perf_counter()
            b = a + b_ns
            reading.until(b + m_ns + pad, streams)
            last = reading.end is not None and all(
                reading.buffer.frontier.get(tp, -1) < b + m_ns + pad for tp in streams
            )
            lo, hi = a - m_ns, (b + m_ns if not last else np.iinfo(np.int64).max)
            rs = reading.buffer.raw(self.name, self.fmt, streams, lo - pad, hi)
            core_end = b if not last else hi
            fr = self._block_frames(rs, carry, shift, lo, hi, a, core_end, b - m_ns)
            t_read += time.perf_counter() - t1
            if fr is not None:
                ca, cb = np.searchsorted(fr.t_ns, [a, core_end])
                core = slice(int(ca), int(cb))
                for jn, at in fr.accel.steps_ns.items():  # the block's own, once each
                    mine = at[(at >= a) & (at < core_end)]
                    if len(mine):
                        steps_ns.setdefault(jn, []).append(mine)
                kinks = fr.accel.kinks_ns
                kinks_ns.append(kinks[(kinks >= a) & (kinks < core_end)])
                t2 = time.perf_counter()
                q, dq, ddq = fr.q[core], fr.dq[core], fr.ddq[core]
                pred = sensor_wrench(model, q, dq, ddq)
                t_dyn += time.perf_counter() - t2
                w, v = fr.wrench[core], fr.valid[core]
                cols = {"wrench": w, "q": q, "dq": dq, "ddq": ddq, "pred": pred}
                store.append(fr.t_ns[core], {**cols, "rest": at_rest(dq, ddq, v)})
                valid_parts.append(v)
                ok_parts.append(v & finite_rows(w - pred))
            if last:
                break
            a = b
            reading.buffer.drop_before(a - m_ns - pad)
            self.say(f"block to {(b - origin) * 1e-9:.0f} s: {store.n} frames")
        while reading.pull():  # the metadata at the file's end
            pass
        head.frames.accel = replace(
            head.frames.accel,
            steps_ns={jn: np.concatenate(v) for jn, v in steps_ns.items()},
            kinks_ns=np.concatenate(kinks_ns),
        )
        self.timings["read"], self.timings["dynamics"] = t_read, t_dyn
        if store.n == 0:
            raise AnalysisError("no frame of the session could be analyzed")
        self.valid = np.concatenate(valid_parts)
        self.ok_all = np.concatenate(ok_parts)

    def _block_frames(
        self,
        rs: RawSession,
        carry: dict[str, tuple[int, float]],
        shift: int,
        lo: int,
        hi: int,
        a: int,
        core_end: int,
        next_from_ns: int,
    ) -> Frames | None:
        """One block's frame table from its messages ``rs`` (log times ``[lo, hi)``; its own
        rows ``[a, core_end)``), in the URDF's terms as the head's; None when its wrench
        cannot be read either."""
        opts, model = self.opts, self.model
        if all(tp in rs.topics for tp in self.streams):
            try:
                blk = to_recording(rs, self.wt, self.jt, velocities_topic=self.vt)
                blk.tf, blk.robot_description = self.tf, self.description
                blk, _ = normalize(blk, model.urdf, opts, carry, self.sensor_name)
                for jn, k in blk.unwrapped.items():
                    self.unwrapped[jn] = self.unwrapped.get(jn, 0) + k
                blk.joints.t_ns = blk.joints.t_ns - shift
                _slice_streams(blk, lo, hi)
                if self.sample is not None:
                    self.sample.offer(blk, a, core_end)
                self.plan.next_from_ns = next_from_ns
                fr = build_frames(
                    blk.wrench,
                    blk.joints,
                    model.joint_names,
                    opts.gap_periods,
                    opts.accel_window_s,
                    [],
                    fixed=opts.fixed_joints,
                    plan=self.plan,
                )
                self.notes.update(blk.warnings)
                return fr
            except ReaderError as exc:
                self.notes.add(str(exc))
        if self.wt not in rs.topics:
            return None
        # the wrench kept, as the whole analysis does
        head = self.head
        return _unjointed(
            rs,
            self.wt,
            head.frames,
            self.tf,
            model.urdf,
            self.sensor_name,
            lo,
            hi,
            self.notes,
            opts,
        )

    def identify_again(self) -> None:
        """A robot the head had to identify, identified again on windows spread over the
        session (longer than :data:`SPREAD_FROM` heads), its prediction stored anew."""
        head, st = self.head, self.st
        self.ident, self.model_note = head.identification, head.model_note
        self.spread_warnings: list[str] = []
        self.superseded: list[str] = []  # the head's lines a session-wide figure replaces
        span_s = (self.store.last_ns[-1] - self.origin) * 1e-9
        sample, ident = self.sample, self.ident
        if sample is None or ident is None or span_s <= SPREAD_FROM * st.head_s:
            return
        t5 = time.perf_counter()
        spread = _identify_spread(sample, head, ident, self.opts, self.say, self.spread_warnings)
        if spread is not None:
            # the head's fit's caveats give way to the spread fit's
            self.spread_warnings += spread.warnings
            self.superseded += ident.warnings
            self.ident, self.model = spread, spread.model
            self.ok_all = self.valid & _predict_again(self.store, self.model)
            first_fit = head.model_note or "identified the robot (--identify)"
            self.model_note = (
                f"{first_fit} — on the head; then identified again on "
                f"{len(spread.sessions)} windows of {st.sample_window_s:g} s spread over "
                f"the session (every {sample.spacing_s:g} s): that model is used"
            )
        self.timings["identify"] = time.perf_counter() - t5

    def compensate(
        self, table_ready: Callable[[Iterator[dict[str, NDArray[Any]]]], None] | None
    ) -> None:
        """The tare and the contacts over the blocks
        (:func:`~ftlog.detect.passes.compensate`); the frame table to ``table_ready`` from
        here."""
        t3 = time.perf_counter()
        blocks = self.blocks = Blocks(
            self.store, self.valid, self.ok_all, self.origin, self.period_s
        )
        settings = pass_settings(self.opts, held=self.head.held)  # (as the head's)
        comp = self.comp = compensate(blocks, settings, identified_of(self.ident))
        blocks.events, blocks.bias = comp.events, comp.bias
        if table_ready is not None:  # final from here: written while the events are localized
            table_ready(table_batches(blocks, self.head.frames))
        self.stats, self.sigma = comp.noise
        self.timings["detect"] = time.perf_counter() - t3

    def localize(self) -> None:
        """Every event localized from its frames read back from disk
        (:func:`~ftlog.engine.localize.localize_all`); the head's data-loss lines give way
        to the whole session's (the blocks' own were per block, with counts of their own)."""
        comp, head, opts = self.comp, self.head, self.opts
        self.say(f"localizing {len(comp.events)} events")
        t4 = time.perf_counter()
        self.surfaces = surfaces_of(self.model, opts)  # the links' shapes, meshes on first use
        lost = _joint_loss(
            self.valid, self.jt, opts.gap_periods, self.period_s, head.frames.joint_period_s
        )
        warnings = [w for w in head.warnings if w not in self.superseded and not LOSS_LINE.match(w)]
        self.warnings = warnings + lost + self.spread_warnings
        blocks, bias, ok, free = self.blocks, comp.bias, comp.ok, comp.free
        self.results, self.evidence = localize_all(
            comp.events,
            lambda e: _window(blocks, bias, ok, free, e, 2.0),  # read back as each comes
            self.model,
            opts,
            self.sigma,
            self.surfaces,
            comp.thresholds,
            self.warnings,
        )
        self.timings["localize"] = time.perf_counter() - t4

    def result(self) -> Analysis:
        """The analysis: the rows the viewer gets (:func:`~ftlog.engine.view.view_rows`),
        the events renumbered onto them, the recording as read, the warnings of it all."""
        head, comp, model, st, store = self.head, self.comp, self.model, self.st, self.store
        end = self.reading.end or End(self.fmt)
        warnings = [w for w in self.warnings if not w.startswith("partial:")]
        warnings += sorted(self.notes - set(warnings))[:20] + end.problems
        if end.partial:
            warnings.insert(0, end.partial)
        view = view_rows(
            self.blocks,
            comp.bias,
            comp.thresholds,
            comp.ok,
            self.results,
            model.joint_names,
            head.frames,
        )
        frames, pred, ext, mag, held, in_contact, local = view
        if not model.external:  # (the readings' units against the predicted load)
            warnings.extend(w for w in unit_checks(model, frames, pred) if w not in warnings)
        described = head.recording
        rec = Recording(
            self.name,
            self.fmt,
            list(self.reading.counts.values()),
            WrenchStream(self.wt, described.wrench.frame_id, frames.t_ns, frames.wrench),
            JointStream(self.jt, frames.t_ns[[0, -1]], [], np.zeros((2, 0)), np.zeros((2, 0))),
            self.description,
            end.metadata,
            [],
            self.tf,
            described.frame_note,
            described.mesh_note,
            self.unwrapped,
            mesh_sources=described.mesh_sources,
            notes=described.notes,
        )
        head_s = min(st.head_s, (store.last_ns[-1] - max(self.origin, self.head_lo)) * 1e-9)
        return Analysis(
            recording=rec,
            robot=robot_part(head, model, self.ident, self.model_note, self.surfaces),
            timeline=TimelinePart(
                frames=frames,
                clock=head.clock,
                joint_shift_ns=head.joint_shift_ns,
                n_frames=store.n,
                n_valid=int(self.valid.sum()),
                block_s=self.block_s,
                head_s=head_s,
                head_from_s=(self.head_lo - self.first) * 1e-9,
            ),
            compensation=CompensationPart(
                predicted=pred, external=ext, bias=comp.bias, residual=self.stats
            ),
            detection=DetectionPart(
                thresholds=comp.thresholds,
                magnitude=mag,
                in_contact=in_contact,
                held_magnitude=held,
            ),
            localization=LocalizationPart(
                events=local,
                evidence=self.evidence,
                note=exact_shape_hint(self.results, self.surfaces, self.evidence),
            ),
            scores=ScoresPart(truth=load_truth(end.metadata)),
            warnings=warnings,
            timings_s=self.timings,
        )


#: the whole analysis' lines about joint states missing (:func:`ftlog.timeline.frames.build_frames`)
LOSS_LINE = re.compile(r"^(\S+: \d+ gaps longer than |\d+ wrench samples lie outside the joint)")


def _joint_loss(
    valid: NDArray[np.bool_], topic: str, gap_periods: float, period_s: float, joint_s: float
) -> list[str]:
    """The whole session's lines about wrench frames without a joint state (``valid`` (N,)
    False), as :func:`ftlog.timeline.frames.build_frames` says them for a session held whole: the
    gaps inside the session, and the frames outside the joint states, less those within a
    joint period of either end (two streams' normal start-up offset)."""
    inv = ~valid
    starts, ends = true_runs(inv)
    n = len(valid)
    gaps = int(np.sum((starts > 0) & (ends < n)))
    tol = math.ceil(joint_s / max(period_s, 1e-9))
    lead = int(ends[0]) if starts.size and starts[0] == 0 else 0
    trail = n - int(starts[-1]) if ends.size and ends[-1] == n else 0
    n_out = int(inv.sum()) - (lead if lead <= tol else 0) - (trail if trail <= tol else 0)
    out = []
    if gaps:
        out.append(
            f"{topic}: {gaps} gaps longer than {gap_periods:g} periods; frames inside them are "
            "not interpolated"
        )
    if n_out > 0:
        out.append(
            f"{n_out} wrench samples lie outside the joint states (before the first, after "
            "the last, or in a gap) and are not analyzed"
        )
    return out


#: a robot identified on the head is identified again on the spread sample when the
#: session is longer than this many heads
SPREAD_FROM = 2.0
#: a window of the spread sample takes part with at least this many valid frames
SPREAD_LEAST_FRAMES = 200


def _identify_spread(
    sample: SpreadSample,
    head: Decided,
    on_head: Identification,
    opts: AnalyzeOptions,
    say: Progress,
    warnings: list[str],
) -> Identification | None:
    """The robot identified again, from the head's nominal model, on the windows of the
    session's spread sample (each with its own bias and drift), as the head was (the
    default's frame budget, or ``--identify``'s). None, with a warning, when that fails:
    the head's identification stays."""
    from ftlog.identification import IdentifySettings, identification_frames, identify_frames

    settings = IdentifySettings(detection=opts.detection, free_margin_s=opts.free_margin_s)
    budget = None if opts.identify else AUTO_IDENTIFY_FRAMES
    if budget is not None:
        settings = replace(settings, max_frames=budget)
    recs = sample.recordings(head.recording)
    say(f"identifying the robot again on {len(recs)} windows spread over the session")
    try:
        per = None if budget is None else max(1000, budget // max(1, len(recs)))
        frames = []
        for r in recs:
            try:
                f = identification_frames(
                    r, on_head.nominal, opts.gap_periods, settings, opts.fixed_joints, per
                )
            except ReaderError:  # no joint state in the window's time (a gap)
                continue
            # a window the joint states partly left holds too little to fit a bias and drift
            if int(f.valid.sum()) >= SPREAD_LEAST_FRAMES:
                frames.append(f)
        if len(frames) < 2:
            warnings.append(
                "fewer than two windows spread over the session hold joint states enough to "
                "identify the robot on; the head's identification is used"
            )
            return None
        origin = sample.t0_ns
        names = [f"window at {(int(f.t_ns[0]) - origin) * 1e-9:.0f} s" for f in frames]
        return identify_frames(on_head.nominal, frames, names, settings, say)
    except (FtlogError, np.linalg.LinAlgError) as exc:
        warnings.append(
            f"identification on the windows spread over the session failed ({exc}); the "
            "head's is used"
        )
        return None


def _predict_again(store: Store, model: RobotModel) -> NDArray[np.bool_]:
    """The stored prediction recomputed with ``model`` a block at a time; returns where
    measured − predicted is finite (N,)."""
    finite = []
    for i, (a, b) in enumerate(store.blocks()):
        q, dq, ddq = (store.read(k, a, b) for k in ("q", "dq", "ddq"))
        pred = sensor_wrench(model, q, dq, ddq)
        store.put("pred", pred, i == 0)
        finite.append(finite_rows(store.read("wrench", a, b) - pred))
    return np.concatenate(finite) if finite else np.zeros(0, bool)
