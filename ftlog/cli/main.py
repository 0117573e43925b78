"""``ftlog`` command line: argument parsing and one place that turns errors into exit codes.

Exit codes (as the mcap CLI): 0 ok, 1 error, 2 usage, 3 finished with data loss or warnings.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ftlog import __version__
from ftlog.errors import FtlogError
from ftlog.option_schema import IDENTIFY, add_arguments, location, namespace_values, positive
from ftlog.option_schema import settings as option_settings
from ftlog.storage.url import is_url, nest, options, redact, set_options
from ftlog.storage.url import join as url_join
from ftlog.storage.url import name as url_name
from ftlog.storage.url import stem as url_stem

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_WARNINGS = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"ftlog: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _urdf_out(text: str) -> Path | str:
    if not text.lower().endswith(".urdf"):
        raise argparse.ArgumentTypeError(f"give the identified model a .urdf name, got {text!r}")
    return location(text)


def _storage_option(text: str) -> tuple[str, Any]:
    from ftlog.storage.url import parse_option

    try:
        return parse_option(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _storage_args(p: argparse.ArgumentParser) -> None:
    """``--storage-option``, for the commands that take URLs."""
    p.add_argument(
        "--storage-option",
        type=_storage_option,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the URLs' file system (fsspec's: endpoint_url=http://host:9000, "
        "anon=true, profile=NAME, client_kwargs.region_name=…); repeatable",
    )


def _frames(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 100:
        raise argparse.ArgumentTypeError(f"need at least 100 frames, got {text!r}")
    return v


SIZE_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def memory_size(text: str) -> int:
    """``--memory-limit``: bytes from ``2G``, ``512M``, ``1.5g``, ``800MiB`` or a number."""
    t = text.strip().lower().removesuffix("ib").removesuffix("b")
    unit = t[-1:] if t[-1:] in SIZE_UNITS and t[-1:] else ""
    try:
        v = float(t[: len(t) - len(unit)]) * SIZE_UNITS[unit]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a size: {text!r} (e.g. 1G, 512M, 2000000000)"
        ) from None
    if not v >= 64 << 20:
        raise argparse.ArgumentTypeError(f"{text!r} is below the least limit, 64M")
    return int(v)


ANALYZE_EXAMPLE = """\
example:
  ftlog analyze fixtures/moving_6dof.mcap --out reports/moving_6dof --figures
  rerun reports/moving_6dof/session.rrd
  ftlog analyze arm.bag ft.bag --urdf robot.urdf.xacro --package-path ~/ws/src
  ftlog analyze shift_8h.mcap --memory-limit 1G
  ftlog analyze netft.bag --wrench-scale=-1,-1   # a sensor that reports the reaction
"""
SIMULATE_EXAMPLE = """\
example:
  ftlog simulate moving-6dof --out session.mcap --seed 3
  ftlog simulate moving-6dof --out s100.mcap --wrench-hz 100 --joint-hz 79 --no-velocities
  ftlog simulate wrist-probe --out tool.mcap --tool-mass 0.4 --urdf-tool-mass 0
  ftlog simulate moving-6dof --out split --layout split-files   # a folder of two files
  ftlog simulate any-robot --robot-urdf tests/data/panda.urdf --out panda.mcap
  ftlog simulate moving-6dof --out abb.mcap --joint-hz 79 --joint-update-hz 40
  ftlog simulate paper-exp2 --out exp2.mcap          # exp2_p01.mcap … exp2_p10.mcap
"""


REPRODUCE_EXAMPLE = """\
example:
  ftlog reproduce paper --out reports/paper
"""


BATCH_EXAMPLE = """\
example:
  ftlog batch fixtures/ --out reports/fleet --jobs 2
"""
INFO_EXAMPLE = """\
example:
  ftlog info fixtures/moving_6dof.mcap --json
"""
CONVERT_EXAMPLE = """\
example:
  ftlog convert fixtures/moving_6dof.mcap --out frames.parquet
"""
IDENTIFY_EXAMPLE = """\
example:
  ftlog identify calibration.mcap --out robot_identified.urdf
  ftlog analyze session.mcap --urdf robot_identified.urdf
"""
CHECK_EXAMPLE = """\
example:
  ftlog check fixtures/
"""


def _analysis_args(p: argparse.ArgumentParser) -> None:
    """The options shared by ``analyze`` and ``batch``: the schema's, and what to write."""
    add_arguments(p)
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    p.add_argument(
        "--figures",
        action="store_true",
        help="draw the report's figures (PNG beside report.md; pip install 'ftlog[plot]')",
    )


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ftlog", description="Collisions from six-axis F/T sensor recordings.")
    p.add_argument("--version", action="version", version=f"ftlog {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    a = sub.add_parser(
        "analyze",
        help="compensate, detect, localize and report one session",
        description="Analyze a session (MCAP, ROS 1 bag, ROS 2 bag folder; one file, several "
        "files of one session, or a folder of them): compensate the F/T sensor for the robot's "
        "gravity and motion, detect collisions, localize them on the robot body, score them "
        "against ground truth when the session carries it, and write events.csv, errors.csv, "
        "frames.parquet, report.md and session.rrd.",
        epilog=ANALYZE_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    a.add_argument(
        "session",
        type=location,
        nargs="+",
        help="the recording (.mcap, .bag, ROS 2 bag folder), or several files of one session "
        "(split bags, joints and wrench recorded apart: merged by time), or a folder of them",
    )
    a.add_argument("--out", type=location, help="output folder (default reports/<first stem>/)")
    _analysis_args(a)
    _storage_args(a)
    a.add_argument(
        "--memory-limit",
        type=memory_size,
        metavar="SIZE",
        help="memory the analysis may take (e.g. 2G; default 1G, or a quarter of the "
        "machine's when less): a recording whose whole analysis would take more is analyzed "
        "in blocks, its frame table on disk meanwhile",
    )
    a.add_argument(
        "--block-seconds",
        type=positive,
        metavar="S",
        help="analyze in blocks of S seconds of frames whatever the recording's size "
        "(default: whole when it fits --memory-limit, else blocks sized from it)",
    )
    a.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")

    bt = sub.add_parser(
        "batch",
        help="analyze many sessions; a fleet report",
        description="Analyze every session (files, or folders of them) into OUT/<stem>/, on a "
        "local pool of processes or a Dask cluster, and write fleet.csv and fleet.md (the "
        "accuracy factor over all events, per robot and per link). Resumable: sessions "
        "already done with the same content, ftlog version and options are skipped.",
        epilog=BATCH_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    bt.add_argument("sessions", nargs="+", type=location, help="sessions or folders of sessions")
    bt.add_argument("--out", type=location, required=True, help="output folder")
    bt.add_argument("--jobs", type=int, help="worker processes (default: the core count)")
    bt.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask scheduler, tcp://host:8786 (pip install 'ftlog[dask]')",
    )
    _analysis_args(bt)
    _storage_args(bt)
    bt.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")

    s = sub.add_parser(
        "simulate",
        help="write a simulated session with its ground truth",
        description="Simulate a session with Pinocchio physics (pip install 'ftlog[sim]') and "
        "write it as ROS 2 MCAP with /robot_description and the ground truth in the "
        "metadata record ftlog.ground_truth.",
        epilog=SIMULATE_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument(
        "scenario",
        help="moving-6dof, free-6dof, wrist-probe, light-push, tool-translate (the probe on a "
        "flange that only translates), hand-guided (a hand on the last link 70 %% of the "
        "time), sliding (contacts that slide 4-6 cm along their links), any-robot (the "
        "robot of --robot-urdf), paper-exp1 or paper-exp2 (ten sessions OUT_p01.mcap … "
        "OUT_p10.mcap, or one with --point)",
    )
    s.add_argument("--out", type=Path, required=True, help="the .mcap to write")
    s.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    s.add_argument("--duration", type=positive, metavar="S", help="session length, s")
    s.add_argument(
        "--mass-error",
        type=float,
        default=0.0,
        help="relative std of link masses of the generating robot (model error)",
    )
    s.add_argument(
        "--com-error",
        type=float,
        default=0.0,
        metavar="M",
        help="std of centre-of-mass coordinates of the generating robot, m",
    )
    s.add_argument(
        "--robot-seed",
        type=int,
        default=0,
        metavar="K",
        help="which generating robot the model error draws (the same K, the same robot in "
        "every session: calibrate on one, analyze another)",
    )
    s.add_argument("--wrench-hz", type=positive, help="wrench rate, Hz (default 1000)")
    s.add_argument("--joint-hz", type=positive, help="joint-state rate, Hz (default 500)")
    s.add_argument(
        "--force-sigma",
        type=float,
        metavar="N",
        help="wrench force noise per axis, N (default 0.2)",
    )
    s.add_argument(
        "--moment-sigma",
        type=float,
        metavar="NM",
        help="wrench moment noise per axis, N·m (default 0.01)",
    )
    s.add_argument(
        "--bias-scale",
        type=float,
        metavar="K",
        help="scale the default sensor bias (2.4, -1.7, 3.1 N …) by K",
    )
    s.add_argument(
        "--drift-scale",
        type=float,
        metavar="K",
        help="scale the default bias drift (0.01, -0.006, 0.012 N/s …) by K",
    )
    s.add_argument("--jitter", type=float, metavar="S", help="stamp jitter σ, s (default 50e-6)")
    s.add_argument(
        "--joint-noise",
        type=float,
        metavar="RAD",
        help="white noise σ on the recorded joint positions, rad (default 0: quantization only)",
    )
    s.add_argument(
        "--encoder-bits", type=int, metavar="B", help="encoder quantum 2^-B rev (default 20)"
    )
    s.add_argument("--no-velocities", action="store_true", help="JointState carries positions only")
    s.add_argument(
        "--clock-offset",
        type=float,
        metavar="S",
        help="the joint states' clock runs this far ahead of the wrench's, s (default 0)",
    )
    s.add_argument(
        "--robot-urdf",
        type=Path,
        metavar="FILE",
        help="any-robot: the robot description to simulate (a URDF file)",
    )
    s.add_argument(
        "--sensor-link",
        metavar="LINK",
        help="any-robot: the sensor's link (default the URDF's root; else a link with one "
        "fixed child joint)",
    )
    s.add_argument(
        "--joint-update-hz",
        type=positive,
        metavar="HZ",
        help="the robot controller updates its joint positions at this rate and its driver "
        "publishes the latest update at --joint-hz (sample and hold: updates republished "
        "unchanged when --joint-hz is higher)",
    )
    s.add_argument(
        "--joint-stamp-delay",
        type=positive,
        metavar="S",
        help="the joint states stamped on arrival: sampled on the controller's regular clock, "
        "each stamp late by an exponential delay of this mean, s (e.g. 0.0005)",
    )
    s.add_argument(
        "--motion",
        choices=("sine", "continuous", "still", "late", "ptp"),
        help="sums of sines with a rest at both ends (sine, default), a rest at the start "
        "only (continuous), no motion (still), a rest for the first third (late), or "
        "point-to-point moves with trapezoidal velocity profiles (ptp: the acceleration "
        "steps at every start and stop)",
    )
    s.add_argument(
        "--tool-mass",
        type=positive,
        metavar="KG",
        help="wrist-probe, tool-translate: the real probe's mass",
    )
    s.add_argument(
        "--package-path",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="moving-6dof: contacts on the links' collision meshes found under DIR "
        "(e.g. tests/data), pushing against the surface's normal",
    )
    s.add_argument(
        "--no-turn",
        nargs="?",
        const=1.0,
        default=0.0,
        type=float,
        metavar="SHARE",
        help="moving-6dof, wrist-probe: pushes whose direction never turns (a steady "
        "obstacle): all of them, or that share of them (0-1, drawn at random)",
    )
    s.add_argument(
        "--two-entry",
        action="store_true",
        help="moving-6dof with --package-path: each push's line of action also enters "
        "another link's mesh (with --no-turn and --motion still, nothing in the wrench "
        "tells the two apart)",
    )
    s.add_argument(
        "--near-end",
        action="store_true",
        help="wrist-probe, light-push: pushes within 15 mm of the probe's free end",
    )
    s.add_argument(
        "--urdf-probe-length",
        type=positive,
        metavar="M",
        help="wrist-probe: the probe's length in the recorded URDF (the real one: 0.15)",
    )
    s.add_argument(
        "--urdf-tool-mass",
        type=float,
        metavar="KG",
        help="wrist-probe, tool-translate: the mass the recorded URDF gives the probe (0: none)",
    )
    s.add_argument(
        "--layout",
        default="plain",
        help="how the recording is laid out: plain, split-publishers, shuffled-names, "
        "extra-joints, empty-names, tf-frame, unstamped-wrench, two-wrench-topics, "
        "split-files (OUT is then a folder), wrapped-continuous (the first and last joints "
        "continuous, reported modulo a turn), prefixed-names (joint names under a tf_prefix)",
    )
    s.add_argument(
        "--point",
        type=int,
        choices=range(1, 11),
        metavar="K",
        help="paper-exp2: only the session of Table 3's row K",
    )
    s.add_argument(
        "--noise-free",
        action="store_true",
        help="paper scenarios: an ideal sensor (the paper's ADAMS conditions)",
    )
    r = sub.add_parser(
        "reproduce",
        help="reproduce the paper's experiments and tables",
        description="Simulate the paper's experiments 1 and 2 (noisy and ideal sensor), analyze "
        "them with ftlog's method and the paper's, and write Tables 2-4 (Markdown and CSV, the "
        "paper's values beside ours) and Figures 11-15 (PNG). Needs the sim extra.",
        epilog=REPRODUCE_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument("target", choices=("paper",), help="what to reproduce")
    r.add_argument("--out", type=Path, default=Path("reports/paper"), help="output folder")
    r.add_argument("--sessions", type=Path, help="keep the simulated sessions in this folder")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    i = sub.add_parser(
        "info",
        help="what a recording holds and what is wrong with it",
        description="Format, time range and, per topic: type, count, rate, gaps, duplicate and "
        "backward stamps, stamp-vs-log-time offset, NaN/inf samples, runs of a constant value.",
        epilog=INFO_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    i.add_argument(
        "session",
        type=location,
        nargs="+",
        help="an MCAP file, ROS 1 bag or ROS 2 bag folder (several: each is described)",
    )
    i.add_argument("--json", action="store_true", help="print one JSON object")
    _storage_args(i)

    v = sub.add_parser(
        "convert",
        help="write the aligned frame table (no analysis)",
        description="Read a session and write its frame table (wrench, and joint states "
        "aligned to the wrench clock, with estimated accelerations) as parquet.",
        epilog=CONVERT_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    v.add_argument(
        "session", type=location, nargs="+", help="the recording, or one session's files"
    )
    v.add_argument("--out", type=location, required=True, help="the .parquet to write")
    add_arguments(
        v,
        ("urdf", "wrench_topic", "joints_topic"),
        {
            "urdf": "robot model (to order the joints; optional)",
            "wrench_topic": None,
            "joints_topic": None,
        },
    )
    _storage_args(v)
    v.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")

    d = sub.add_parser(
        "identify",
        help="identify inertial parameters, sensor bias and drift; write a URDF",
        description="Identify the robot from its own recordings: the base inertial "
        "parameters (least squares on collision-free frames, detected contacts excluded, "
        "jointly with each session's sensor bias and linear drift), then the physically "
        "consistent parameters nearest the nominal URDF's that reproduce them. Writes OUT "
        "(the input URDF with only its <inertial> elements changed), OUT's stem + .params.csv "
        "(per parameter: nominal, identified, uncertainty, excited) and + .md (the report).",
        epilog=IDENTIFY_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    d.add_argument(
        "sessions",
        nargs="+",
        type=location,
        help="recordings of one robot and sensor (a folder of files: one session in parts)",
    )
    d.add_argument("--out", type=_urdf_out, required=True, help="the identified .urdf to write")
    add_arguments(
        d,
        IDENTIFY,
        {
            "urdf": "nominal model (default: the first session's)",
            "fixed_joint": "a URDF joint the recordings do not carry, held at VALUE; repeatable",
            "joint_prefix": "the prefix the recordings' joint names carry beyond the URDF's, "
            "where several do",
            "payload": "a tool the URDF does not describe, fixed to the sensor (as in analyze)",
        },
    )
    d.add_argument(
        "--max-frames",
        type=_frames,
        default=60_000,
        metavar="N",
        help="frames used over all sessions, evenly strided (default 60000)",
    )
    d.add_argument(
        "--prior-mass",
        type=positive,
        default=0.1,
        metavar="REL",
        help="prior std of each body's mass, relative to the nominal (default 0.1)",
    )
    d.add_argument(
        "--prior-com",
        type=positive,
        default=0.01,
        metavar="M",
        help="prior std of each centre-of-mass coordinate, m (default 0.01)",
    )
    d.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    _storage_args(d)

    c = sub.add_parser(
        "check",
        help="re-analyze the stored fixtures and compare with their expected results",
        description="Re-analyze every session named by FOLDER/expected/*.json and print one "
        "line per result that moved past its tolerance; exit 1 if any did.",
        epilog=CHECK_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    c.add_argument("folder", type=location, help="the fixtures folder")
    c.add_argument(
        "--update",
        action="store_true",
        help="rewrite the expected results from this version's analysis",
    )
    c.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    _storage_args(c)
    return p


class _Bar:
    """Progress on a terminal: one tqdm bar, fed from the progress lines (``read X of Y
    MiB``, ``[k/N] session: …``); other lines become its description."""

    _READ = re.compile(r"read (\d+) of (\d+) MiB")
    _BATCH = re.compile(r"\[(\d+)/(\d+)\] (.*)")

    def __init__(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=0, file=sys.stderr, leave=False, dynamic_ncols=True)

    def __call__(self, msg: str) -> None:
        m = self._READ.match(msg) or self._BATCH.match(msg)
        if m:
            done, total = int(m[1]), int(m[2])
            self.bar.unit = "MiB" if m.re is self._READ else " sessions"
            self.bar.total = total
            self.bar.n = done
            if m.re is self._BATCH:
                self.bar.set_description(m[3][:40], refresh=False)
            self.bar.refresh()
        else:  # a new stage: what was counted is done
            if self.bar.total:
                self.bar.n = self.bar.total
            self.bar.set_description(msg[:60])

    def close(self) -> None:
        self.bar.close()


def _progress(quiet: bool):  # type: ignore[no-untyped-def]
    """None with ``-q``; a progress bar when stderr is a terminal; plain lines otherwise."""
    if quiet:
        return None
    if sys.stderr.isatty() and not os.environ.get("CI"):
        try:
            bar = _Bar()
        except ImportError:
            pass
        else:
            _BARS.append(bar)
            return bar
    return lambda msg: print(f"ftlog: {msg}", file=sys.stderr, flush=True)


_BARS: list[_Bar] = []


def _close_bars() -> None:
    """End the progress bars (before the summary and warnings are printed)."""
    while _BARS:
        _BARS.pop().close()


def _reads_note() -> None:
    """One line per object read from a store: the bytes read against its size."""
    from ftlog.io.remote import reads

    for url, got, size, _ in reads(clear=True):
        share = f" ({100 * got / size:.1f} %)" if size else ""
        print(
            f"ftlog: note: {redact(url)}: read {got / 2**20:.2f} of {size / 2**20:.2f} MiB{share}",
            file=sys.stderr,
        )


def cmd_analyze(args: argparse.Namespace) -> int:
    from ftlog.export.session import analyze_to
    from ftlog.options import analyze_options

    opts = analyze_options(namespace_values(args))
    session = args.session[0] if len(args.session) == 1 else args.session
    first = args.session[0]
    if args.out is not None:
        out = args.out
    elif is_url(first):
        out = Path("reports") / url_stem(first)
    else:
        out = Path("reports") / (first.stem if first.is_file() else first.name)
    from ftlog.engine.run import EngineSettings
    from ftlog.export.session import default_memory_limit
    from ftlog.storage.outputs import output_dir

    engine = EngineSettings(
        block_s=args.block_seconds, memory_limit=args.memory_limit or default_memory_limit()
    )
    with output_dir(out) as local:
        result = analyze_to(
            session,
            local,
            opts,
            _progress(args.quiet),
            rrd=not args.no_rrd,
            figures=args.figures,
            engine=engine,
        )
    _close_bars()
    _reads_note()
    for w in result.warnings:
        print(f"ftlog: warning: {w}", file=sys.stderr)
    for note in (*result.recording.notes, result.robot.note, result.localization.note):
        if note:
            print(f"ftlog: note: {note}", file=sys.stderr)
    timeline = result.timeline
    if timeline.block_s:
        print(
            f"ftlog: note: analyzed in blocks of {timeline.block_s:g} s; the model, the clock "
            f"offset and the filters come from {timeline.head_text()}",
            file=sys.stderr,
        )
    if result.recording.mesh_note and args.package_path:
        print(f"ftlog: note: {result.recording.mesh_note}", file=sys.stderr)
    n_loc = sum(e.loc.localized for e in result.localization.events)
    r = result.compensation.residual
    line = (
        f"ftlog: {' + '.join(url_name(p) for p in args.session)}: "
        f"{len(result.localization.events)} events "
        f"({n_loc} localized), "
        f"residual RMS {r.force_rms_n:.3g} N / {r.moment_rms_nm:.3g} N·m"
    )
    if result.scores.score is not None and not result.scores.score.contacts:
        line += f"; truth: no contact, {len(result.scores.score.false_events)} false events"
    elif result.scores.score is not None:
        med = result.scores.score.medians()
        line += (
            f"; truth: {result.scores.score.n_found}/{len(result.scores.score.contacts)} found, "
            f"{len(result.scores.score.false_events)} false, median error "
            f"{med['pos_err_m'] * 1e3:.2f} mm / {med['force_pct']:.2f} %"
        )
    print(f"{line}; outputs in {out}", file=sys.stderr)
    return EXIT_WARNINGS if result.warnings else EXIT_OK


def cmd_identify(args: argparse.Namespace) -> int:
    from ftlog.export.identified import write_identification
    from ftlog.identification import IdentifySettings, identify_sessions
    from ftlog.options import analyze_options

    opts = analyze_options(namespace_values(args))
    settings = IdentifySettings(
        max_frames=args.max_frames, prior_mass=args.prior_mass, prior_com_m=args.prior_com
    )
    from ftlog.storage.outputs import output_file

    ident, warnings = identify_sessions(args.sessions, opts, settings, _progress(args.quiet))
    _close_bars()
    with output_file(args.out) as local:
        paths, notes = write_identification(ident, local)
    written = [str(p) for p in paths]
    if is_url(args.out):
        written = [url_join(str(args.out).rsplit("/", 1)[0], p.name) for p in paths]
    for w in [*warnings, *ident.warnings, *notes]:
        print(f"ftlog: warning: {w}", file=sys.stderr)
    for n in ident.notes:
        print(f"ftlog: note: {n}", file=sys.stderr)
    f = ident.fit
    before = max(s.rms_nominal[1] for s in ident.sessions)
    after = max(s.rms_identified[1] for s in ident.sessions)
    print(
        f"ftlog: identified {len(f.beta)} base parameters ({int(f.excited.sum())} excited) on "
        f"{f.n_frames} frames of {len(ident.sessions)} session(s); collision-free moment "
        f"residual RMS {before:.3g} -> {after:.3g} N·m; wrote {', '.join(written)}",
        file=sys.stderr,
    )
    return EXIT_WARNINGS if warnings or ident.warnings or notes else EXIT_OK


def cmd_batch(args: argparse.Namespace) -> int:
    from ftlog.fleet import batch_options, run_batch

    opts = batch_options(
        option_settings(namespace_values(args)), rrd=not args.no_rrd, figures=args.figures
    )
    res = run_batch(
        args.sessions,
        args.out,
        opts,
        args.jobs,
        args.scheduler,
        progress=_progress(args.quiet),
        storage=options(),
    )
    _close_bars()
    for s in res.failed:
        print(f"ftlog: warning: {s['session']}: {s['error']}", file=sys.stderr)
    ok = len(res.summaries) - len(res.failed)
    print(
        f"ftlog: batch: {ok} of {len(res.summaries)} sessions analyzed ({len(res.ran)} now, "
        f"{len(res.skipped)} already done); fleet report in {url_join(str(args.out), 'fleet.md')}",
        file=sys.stderr,
    )
    return EXIT_WARNINGS if res.failed else EXIT_OK


def _noise(args: argparse.Namespace) -> Any:
    """The sensor model the options ask for, or None for the default."""
    from dataclasses import replace

    from ftlog.sim.session import SensorNoise

    base = SensorNoise()
    changes: dict[str, Any] = {}
    if args.force_sigma is not None:
        changes["force_sigma_n"] = args.force_sigma
    if args.moment_sigma is not None:
        changes["moment_sigma_nm"] = args.moment_sigma
    if args.bias_scale is not None:
        changes["bias"] = tuple(b * args.bias_scale for b in base.bias)
    if args.drift_scale is not None:
        changes["drift_per_s"] = tuple(d * args.drift_scale for d in base.drift_per_s)
    if args.jitter is not None:
        changes["stamp_jitter_s"] = args.jitter
    if args.encoder_bits is not None:
        changes["encoder_bits"] = args.encoder_bits
    return replace(base, **changes) if changes else None


def cmd_simulate(args: argparse.Namespace) -> int:
    from ftlog.sim.scenarios import PAPER_SCENARIOS, run_scenario

    if args.scenario in PAPER_SCENARIOS:
        from ftlog.paper.experiments import simulate_paper

        kw: dict[str, object] = {"point": args.point} if args.point else {}
        if args.seed is not None:
            kw["seed"] = args.seed
        paths = simulate_paper(args.scenario, args.out, noisy=not args.noise_free, **kw)
        print(
            f"ftlog: wrote {len(paths)} session(s): {', '.join(str(p) for p in paths)}",
            file=sys.stderr,
        )
        return EXIT_OK

    opts: dict[str, object] = {}
    if args.seed is not None:
        opts["seed"] = args.seed
    if args.duration is not None:
        opts["duration_s"] = args.duration
    if args.mass_error:
        opts["mass_error"] = args.mass_error
    if args.com_error:
        opts["com_error_m"] = args.com_error
    if args.robot_seed:
        opts["robot_seed"] = args.robot_seed
    for key in (
        "wrench_hz",
        "joint_hz",
        "joint_update_hz",
        "motion",
        "tool_mass",
        "urdf_tool_mass",
        "urdf_probe_length",
    ):
        if getattr(args, key) is not None:
            opts[key] = getattr(args, key)
    if args.joint_noise:
        opts["joint_noise_rad"] = args.joint_noise
    if args.clock_offset:
        opts["clock_offset_s"] = args.clock_offset
    if args.joint_stamp_delay:
        opts["joint_stamp_delay_s"] = args.joint_stamp_delay
    if args.robot_urdf is not None:
        opts["robot_urdf"] = args.robot_urdf
    if args.sensor_link is not None:
        opts["sensor_link"] = args.sensor_link
    if args.no_velocities:
        opts["joint_velocities"] = False
    if args.near_end:
        opts["near_end"] = True
    if args.two_entry:
        opts["two_entry"] = True
    if args.no_turn >= 1.0:
        opts["turn"] = False
    elif args.no_turn > 0.0:
        opts["no_turn_share"] = args.no_turn
    if args.package_path:
        opts["package_paths"] = list(args.package_path)
    if args.layout != "plain":
        opts["layout"] = args.layout
    noise = _noise(args)
    if noise is not None:
        opts["noise"] = noise
    truth = run_scenario(args.scenario, args.out, **opts)
    print(
        f"ftlog: wrote {args.out}: {truth['duration_s']:g} s, {len(truth['contacts'])} contacts",
        file=sys.stderr,
    )
    return EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ftlog.paper.reproduce import reproduce_paper

    res = reproduce_paper(args.out, _progress(args.quiet), args.sessions)
    worst = res["max_pos_pct"]
    assert isinstance(worst, dict)
    print(
        "ftlog: worst position error (Eq. 39): "
        + ", ".join(f"{k} {v:.3f} %" for k, v in worst.items())
        + f"; written to {args.out}",
        file=sys.stderr,
    )
    return EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    from ftlog.check import CheckError, check

    if is_url(args.folder):
        if args.update:
            raise CheckError("--update rewrites the expected results: give a local folder")
        import tempfile

        from ftlog.storage.remote import download_tree

        with tempfile.TemporaryDirectory(prefix="ftlog-check-") as tmp:
            download_tree(str(args.folder), Path(tmp))
            report = check(Path(tmp), False, _progress(args.quiet))
    else:
        report = check(args.folder, args.update, _progress(args.quiet))
    for line in report.diffs:
        print(line)
    if report.diffs:
        print(
            f"ftlog: error: {len(report.diffs)} results moved past their tolerance", file=sys.stderr
        )
        return EXIT_ERROR
    verb = "updated" if args.update else "ok"
    print(f"ftlog: {verb}: {', '.join(report.checked)}", file=sys.stderr)
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    import json

    from ftlog.io.info import render_info, session_info

    info = session_info(args.session)  # several files: one session, merged
    _reads_note()
    print(json.dumps(info) if args.json else render_info(info))
    for line in ([info["partial"]] if info["partial"] else []) + info["problems"]:
        print(f"ftlog: warning: {line}", file=sys.stderr)
    return EXIT_WARNINGS if info["partial"] or info["problems"] else EXIT_OK


def cmd_convert(args: argparse.Namespace) -> int:
    from ftlog.convert import convert
    from ftlog.storage.outputs import output_file

    with output_file(args.out) as local:
        warnings = convert(
            args.session,
            local,
            args.urdf,
            args.wrench_topic,
            args.joints_topic,
            _progress(args.quiet),
        )
    _close_bars()
    _reads_note()
    for w in warnings:
        print(f"ftlog: warning: {w}", file=sys.stderr)
    print(f"ftlog: wrote {args.out}", file=sys.stderr)
    return EXIT_WARNINGS if warnings else EXIT_OK


COMMANDS = {
    "info": cmd_info,
    "convert": cmd_convert,
    "analyze": cmd_analyze,
    "batch": cmd_batch,
    "simulate": cmd_simulate,
    "reproduce": cmd_reproduce,
    "check": cmd_check,
    "identify": cmd_identify,
}


def _tune_heap(args: argparse.Namespace) -> None:
    """The heap policy for the largest session the command reads (``ftlog batch``'s workers
    choose theirs per session)."""
    from ftlog.heap import session_bytes, tune_heap

    if args.command == "batch":
        return
    one = getattr(args, "session", None)  # one session, maybe in several files: their sum
    if one is not None:
        tune_heap(sum(session_bytes([p]) for p in one))
        return
    tune_heap(session_bytes(getattr(args, "sessions", None) or []))


#: the BLAS libraries' own thread pools, unless the user set them: ftlog's block threads use
#: the cores, and a BLAS pool spinning beside them took the CPU they needed (``ftlog
#: analyze`` of an hour at 1 kHz on 2 cores: 22 s with OpenBLAS's pool, 18 s without)
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (the console script exits with it)."""
    for var in BLAS_THREADS:  # (read when numpy loads: the commands import it later)
        os.environ.setdefault(var, "1")
    args = build_parser().parse_args(argv)
    set_options(nest(dict(getattr(args, "storage_option", []))))
    if is_url(getattr(args, "urdf", None)) and args.command != "batch":
        from ftlog.dynamics.resources import description_file

        try:  # the model's parser reads a file (a batch's workers copy it for themselves)
            args.urdf = description_file(args.urdf, getattr(args, "package_path", None) or ())
        except FtlogError as exc:
            print(f"ftlog: error: {redact(str(exc))}", file=sys.stderr)
            return EXIT_ERROR
    _tune_heap(args)
    try:
        try:
            return COMMANDS[args.command](args)
        finally:
            _close_bars()  # also before an error line
    except FtlogError as exc:
        print(f"ftlog: error: {redact(str(exc))}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("ftlog: error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not a bad input: still one line, unless debugging
        if os.environ.get("FTLOG_DEBUG"):
            raise
        print(
            f"ftlog: error: internal error ({type(exc).__name__}: {redact(str(exc))}); "
            "rerun with FTLOG_DEBUG=1 for a traceback and please report it",
            file=sys.stderr,
        )
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
