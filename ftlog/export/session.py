"""Write every output of one analysis into a folder."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from ftlog.engine.choices import Hooks, Progress
from ftlog.engine.result import Analysis, RobotSeries, Series
from ftlog.engine.run import Blocks, EngineSettings, analyze_blocks
from ftlog.engine.stages import analyze
from ftlog.errors import FtlogError
from ftlog.export.report import write_report
from ftlog.export.rrd import RrdStream, write_rrd
from ftlog.export.tables import (
    errors_frame,
    events_frame,
    frame_table,
    tracks_frame,
    write_columns_parquet,
    write_csv,
    write_parquet,
    write_parquet_batches,
)
from ftlog.io.session import Paths, session_sources
from ftlog.options import AnalyzeOptions
from ftlog.parallel import threads
from ftlog.storage.remote import bytes_of

__all__ = [
    "BASE_BYTES",
    "SEQUENTIAL_FROM_FRAMES",
    "WHOLE_BYTES_PER_FILE_BYTE",
    "analyze_to",
    "default_memory_limit",
    "in_blocks",
    "write_outputs",
]

# From this many frames (17 minutes at 1 kHz) the frame table's encoding, which holds a few
# hundred MB of Arrow buffers, is waited for before the rerun recording, which holds as many:
# overlapping them put an hour-long session's peak RSS over 2 GiB in one run of three.
SEQUENTIAL_FROM_FRAMES = 1_000_000


def _table_first(a: Analysis) -> bool:
    """Whether the frame table must be written before the rest (see the constant)."""
    return a.timeline.frames.t_ns.size >= SEQUENTIAL_FROM_FRAMES


def write_outputs(a: Analysis, out: Path, rrd: bool = True, figures: bool = False) -> list[Path]:
    """``events.csv``, ``errors.csv`` (with ground truth), ``frames.parquet``, ``report.md``,
    ``robot_identified.{urdf,params.csv,md}`` (with ``--identify``), ``session.rrd`` and,
    with ``figures``, the report's PNG figures in ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    if threads() < 2:
        write_columns_parquet(frame_table(a), out / "frames.parquet")
        written = _write_rest(a, out, rrd, figures)
    else:
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ftlog-parquet") as pool:
            # the frame table is encoded and compressed on another thread (pyarrow lets go
            # of the interpreter) while the rest, the rerun recording above all, is written
            table = pool.submit(write_columns_parquet, frame_table(a), out / "frames.parquet")
            if _table_first(a):
                table.result()
            written = _write_rest(a, out, rrd, figures)
            table.result()
    written.insert(1, out / "frames.parquet")
    return written


def default_memory_limit() -> int:
    """The memory an analysis may take by default: 1 GiB, or a quarter of the machine's
    memory when that is less."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 4 << 30
    return int(min(1 << 30, total // 4))


#: the whole-session analysis' peak memory per byte of recording, with the interpreter's
#: own (measured: 1.9 GiB for a 454 MiB hour-long zstd MCAP; bags are larger per frame)
WHOLE_BYTES_PER_FILE_BYTE = 4.0
BASE_BYTES = 300 << 20


def in_blocks(path: Paths, engine: EngineSettings) -> bool:
    """Whether a session goes to the block engine: one recording (MCAP file or bag, local or
    at a URL), or the several files of one session, that the whole-session analysis would
    hold in more than ``engine.memory_limit``, or any such when the blocks' length is given.
    An object's size is the store's (nothing of it is read for it)."""
    from ftlog.engine.source import can_stream

    try:
        paths = session_sources(path)
    except FtlogError:  # the analysis says what is wrong
        return False
    if not all(can_stream(p) for p in paths):
        return False
    if engine.block_s is not None:
        return True
    try:
        size = sum(bytes_of(p) for p in paths)
    except (OSError, FtlogError):
        return False
    return BASE_BYTES + WHOLE_BYTES_PER_FILE_BYTE * size > engine.memory_limit


def analyze_to(
    path: Paths,
    out: Path,
    opts: AnalyzeOptions | None = None,
    progress: Progress | None = None,
    rrd: bool = True,
    figures: bool = False,
    engine: EngineSettings | None = None,
) -> Analysis:
    """``ftlog analyze``: :func:`ftlog.engine.stages.analyze` and :func:`write_outputs`, with the
    frame table written on another thread from the moment it is final (localization and the
    other outputs go on meanwhile). The same files as ``write_outputs(analyze(path), out)``.

    A recording whose whole-session analysis would not fit ``engine.memory_limit`` is
    analyzed in blocks (:mod:`ftlog.engine`), its frame table written a block at a time."""
    engine = engine or EngineSettings(memory_limit=default_memory_limit())
    blocked = in_blocks(path, engine)
    if not blocked and threads() < 2:
        a = analyze(path, opts, progress)
        write_outputs(a, out, rrd, figures)
        return a
    out.mkdir(parents=True, exist_ok=True)
    table = out / "frames.parquet"
    blocks: Blocks | None = None
    stream: RrdStream | None = None
    with (
        ThreadPoolExecutor(max_workers=2, thread_name_prefix="ftlog-write") as pool,
        # one stream's calls in order, beside the frame table's encoding
        ThreadPoolExecutor(max_workers=1, thread_name_prefix="ftlog-rrd") as rrd_pool,
    ):
        futs: list[Future[None]] = []
        series: list[Future[None]] = []
        logged: RobotSeries | None = None  # the robot the stream logs
        has_series = False  # whether the stream logs series too

        def ready(cols: dict[str, Any]) -> None:
            # given again (a check changed the table): written after the first, over it
            before = list(futs)

            def write() -> None:
                for f in before:
                    f.exception()
                write_columns_parquet(cols, table)

            futs.append(pool.submit(write))

        def streamed(r: RobotSeries) -> bool:
            # a long session's recording waits for the table: see SEQUENTIAL_FROM_FRAMES
            return rrd and r.frames.t_ns.size < SEQUENTIAL_FROM_FRAMES

        def start(r: RobotSeries) -> None:
            nonlocal stream, logged
            stream, logged = RrdStream(r.recording_id, out / "session.rrd"), r
            series.append(rrd_pool.submit(stream.robot, r))

        def robot_ready(r: RobotSeries) -> None:
            # the robot's poses, logged while the contacts are detected
            if stream is None and streamed(r):
                start(r)

        def series_ready(s: Series) -> None:
            # the series, logged while the contacts are localized
            nonlocal stream, has_series
            robot = s.robot()
            if not streamed(robot):
                return
            if (
                stream is not None
                and logged is not None
                and (has_series or not logged.same_poses(robot))
            ):
                # the series again (a check changed them), or a clock offset corrected since
                # the robot was posed (its frames are gone): the recording starts over
                for f in series:
                    f.exception()
                stream.abort()
                stream = None
                series.clear()
            if stream is None:
                start(robot)
            assert stream is not None
            series.append(rrd_pool.submit(stream.series, s))
            has_series = True

        def batches_ready(batches: Iterator[dict[str, Any]]) -> None:
            futs.append(pool.submit(write_parquet_batches, batches, table))

        failed = True
        try:
            if blocked:  # one row group a block, read back from the blocks on disk
                a, blocks = analyze_blocks(path, opts, engine, progress, batches_ready)
            else:
                a = analyze(path, opts, progress, Hooks(ready, series_ready, robot_ready))
                if _table_first(a):
                    for f in futs:
                        f.result()
            for f in series:
                f.result()
            _write_rest(a, out, rrd, figures, stream)
            for f in futs:
                f.result()
            failed = False
        finally:
            for f in futs + series:  # the table is done with (the blocks are read until then)
                f.exception()
            if blocks is not None:
                blocks.store.close()
            if failed:  # no frame table, nor a recording, of an analysis that failed
                table.unlink(missing_ok=True)
                if stream is not None:
                    stream.abort()
    return a


def _write_rest(
    a: Analysis, out: Path, rrd: bool, figures: bool = False, stream: RrdStream | None = None
) -> list[Path]:
    """Every output but the frame table; the rerun recording finished on ``stream`` when
    its series were logged there already."""
    written = []
    pictures: list[str] = []
    if figures:
        from ftlog.export.figures import NAMES
        from ftlog.export.figures import figures as draw

        draw(a, out, close=True)
        pictures = [n for n in NAMES if (out / n).exists()]
        written += [out / n for n in pictures]
    ev = events_frame(a)
    write_csv(ev, out / "events.csv")
    written.append(out / "events.csv")
    err = errors_frame(a)
    if err is not None:
        write_csv(err, out / "errors.csv")
        written.append(out / "errors.csv")
    tracks = tracks_frame(a)
    if tracks is not None:  # contacts that slide: a point per window of their time
        write_parquet(tracks, out / "tracks.parquet")
        written.append(out / "tracks.parquet")
    else:  # not an earlier run's
        (out / "tracks.parquet").unlink(missing_ok=True)
    if a.robot.identification is not None:
        from ftlog.export.identified import write_identification

        paths, notes = write_identification(a.robot.identification, out / "robot_identified.urdf")
        written += paths
        a.warnings.extend(notes)
    # before the report, which states the peak memory; a stream is the caller's, who
    # aborts it when anything fails
    if stream is not None:
        stream.finish(a)
    elif rrd:
        write_rrd(a, out / "session.rrd")
    write_report(a, ev, err, out / "report.md", pictures)
    written.append(out / "report.md")
    if rrd:
        written.append(out / "session.rrd")
    return written
