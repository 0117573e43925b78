"""The Python API: the CLI's work as functions, results as polars tables.

>>> import ftlog
>>> a = ftlog.analyze("fixtures/moving_6dof.mcap")
>>> a.events.select("event_id", "link", "localized").head(3)
shape: (3, 3)
┌──────────┬────────────────┬───────────┐
│ event_id ┆ link           ┆ localized │
│ ---      ┆ ---            ┆ ---       │
│ i64      ┆ str            ┆ bool      │
╞══════════╪════════════════╪═══════════╡
│ 0        ┆ upper_arm_link ┆ true      │
│ 1        ┆ forearm_link   ┆ true      │
│ 2        ┆ wrist_1_link   ┆ true      │
└──────────┴────────────────┴───────────┘

Every function raises only the :class:`~ftlog.errors.FtlogError` family for bad input (one
line that says what is wrong), as the CLI prints it.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar
from warnings import warn

import polars as pl

from ftlog.detect.residual import ResidualStats
from ftlog.dynamics.model import RobotModel
from ftlog.engine.choices import Progress
from ftlog.engine.result import Analysis as _Result
from ftlog.engine.stages import analyze as _analyze
from ftlog.errors import AnalysisError
from ftlog.io.recording import Recording
from ftlog.io.session import Paths, read_session
from ftlog.option_schema import BY_KEYWORD, IDENTIFY, NAMES, docs, settings
from ftlog.options import AnalyzeOptions, analyze_options
from ftlog.robot import session_model, wrench_chooser
from ftlog.storage.url import StorageError, nest, parse_option, using
from ftlog.storage.url import options as storage_options
from ftlog.timeline.frames import build_frames

__all__ = ["Analysis", "Session", "analyze", "batch", "identify", "read", "simulate"]

#: the keywords named otherwise than their flags in 0.1 (``bias_mode`` for ``--bias``):
#: still taken for one more release, with a DeprecationWarning naming the new one
RENAMED = {
    "fixed_joints": "fixed_joint",
    "xacro_args": "xacro_arg",
    "package_paths": "package_path",
    "bias_mode": "bias",
    "bias_window_s": "bias_window",
    "accel_window_s": "accel_window",
    "time_offset_s": "time_offset",
    "shape_tolerance_m": "shape_tolerance",
}
#: the options :func:`read` takes (those of reading a session and its model)
READ = (
    "urdf",
    "xacro_arg",
    "package_path",
    "wrench_topic",
    "joints_topic",
    "sensor_frame",
    "fixed_joint",
    "joint_prefix",
    "accel_window",
)
StorageOption = Mapping[str, Any] | Sequence[str] | None
STORAGE_DOC = """storage_option : dict or list of str, optional
    The URLs' storage options, as ``--storage-option KEY=VALUE`` gives them (fsspec's
    keyword arguments of the store's file system; ``a.b`` nests), for this call; default:
    those of :func:`ftlog.storage.url.set_options`."""

_F = TypeVar("_F", bound=Callable[..., Any])


def _takes(names: Sequence[str]) -> Callable[[_F], _F]:
    """The decorated function takes the options ``names`` as keywords (its ``**options``),
    and ``storage_option``: its signature shows them, with their defaults, and its
    docstring's ``{options}`` lists them, both from :mod:`ftlog.option_schema`."""

    def deco(fn: _F) -> _F:
        sig = inspect.signature(fn)
        params = [p for p in sig.parameters.values() if p.kind is not p.VAR_KEYWORD]
        at = next((i for i, p in enumerate(params) if p.kind is p.KEYWORD_ONLY), len(params))
        kw = inspect.Parameter.KEYWORD_ONLY
        options = [inspect.Parameter(n, kw, default=BY_KEYWORD[n].default) for n in names]
        fn.__signature__ = sig.replace(  # type: ignore[attr-defined]
            parameters=[*params[:at], *options, *params[at:]]
        )
        text = f"{docs(names)}\n{STORAGE_DOC}"
        fn.__doc__ = (fn.__doc__ or "").replace("{options}", text.replace("\n", "\n    "))
        return fn

    return deco


def _renamed(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` with the keywords of :data:`RENAMED` under their new names (warned)."""
    out = dict(options)
    for old, new in RENAMED.items():
        if old not in out:
            continue
        if new in out:
            raise AnalysisError(f"{old}= and {new}= are one option: give {new}= only")
        warn(
            f"{old}= is deprecated: use {new}= (the name of --{new.replace('_', '-')})",
            DeprecationWarning,
            stacklevel=3,
        )
        out[new] = out.pop(old)
    return out


def _storage(given: StorageOption) -> dict[str, Any] | None:
    """The storage options of ``storage_option`` (None: the process')."""
    if given is None:
        return None
    try:
        pairs = given.items() if isinstance(given, Mapping) else [parse_option(t) for t in given]
    except ValueError as exc:
        raise StorageError(f"storage_option: {exc}") from None
    return nest(dict(pairs))


@dataclass
class Session:
    """A recording read and aligned, without analysis (:func:`read`).

    Attributes
    ----------
    frames : polars.DataFrame
        The frame table (``schemas/frame_table.json`` without the analysis' columns): one
        row per wrench sample, SI units.
    topics : polars.DataFrame
        One row per topic: ``topic``, ``type``, ``count``, ``first_ns``, ``last_ns``.
    robot : RobotModel or None
        The robot model, when the recording or ``urdf`` gives one.
    warnings : list of str
        What was wrong with the data, one line each.
    recording : Recording
        The decoded streams.
    """

    frames: pl.DataFrame
    topics: pl.DataFrame
    robot: RobotModel | None
    warnings: list[str]
    recording: Recording


@_takes(READ)
def read(path: Paths, *, storage_option: StorageOption = None, **options: Any) -> Session:
    """Read a recording (or one session's files) into the frame table.

    Parameters
    ----------
    path : a recording (MCAP, ROS 1 bag, ROS 2 bag folder), several files of one session,
        or a folder of them
    {options}

    Returns
    -------
    Session

    Examples
    --------
    >>> import ftlog
    >>> s = ftlog.read("fixtures/moving_6dof.mcap")
    >>> s.frames.height, s.frames["valid"].mean() > 0.99
    (30000, True)
    >>> s.topics["topic"].to_list()
    ['/robot_description', '/joint_states', '/ft_sensor/wrench']
    """
    opts = analyze_options(_renamed(options), READ)
    with using(_storage(storage_option)):
        return _read(path, opts)


def _read(path: Paths, opts: AnalyzeOptions) -> Session:
    rec = read_session(path, opts.wrench_topic, opts.joints_topic, None, wrench_chooser(opts))
    warnings = list(rec.warnings)
    robot: RobotModel | None = None
    joints = list(rec.joints.names)
    if opts.urdf is not None or rec.robot_description:
        robot, _, rec = session_model(rec, opts)
        joints = robot.joint_names
        warnings = list(rec.warnings)
    fr = build_frames(
        rec.wrench,
        rec.joints,
        joints,
        opts.gap_periods,
        opts.accel_window_s,
        warnings,
        fixed=opts.fixed_joints,
    )
    topics = pl.DataFrame(
        {
            "topic": [t.topic for t in rec.topics],
            "type": [t.type for t in rec.topics],
            "count": [t.count for t in rec.topics],
            "first_ns": [t.first_ns for t in rec.topics],
            "last_ns": [t.last_ns for t in rec.topics],
        }
    )
    return Session(fr.to_polars(), topics, robot, warnings, rec)


@dataclass
class Analysis:
    """One session analyzed (:func:`analyze`): the tables ``ftlog analyze`` writes, as polars
    DataFrames, and the engine's full result in ``result``.

    Attributes
    ----------
    result : ftlog.engine.result.Analysis
        Everything the exporters use, in parts: the robot (``result.robot.model``), the
        timeline (``result.timeline.frames``), the compensation (bias, predicted and external
        wrench as numpy arrays), the detection (thresholds), the localization (the events)
        and the scores.
    """

    result: _Result
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def events(self) -> pl.DataFrame:
        """One row per event, the columns of ``events.csv`` (``schemas/events.json``)."""
        if "events" not in self._cache:
            from ftlog.export.tables import events_frame

            self._cache["events"] = events_frame(self.result)
        out: pl.DataFrame = self._cache["events"]
        return out

    @property
    def errors(self) -> pl.DataFrame | None:
        """One row per ground-truth contact (``errors.csv``), or None without ground truth."""
        if "errors" not in self._cache:
            from ftlog.export.tables import errors_frame

            self._cache["errors"] = errors_frame(self.result)
        out: pl.DataFrame | None = self._cache["errors"]
        return out

    @property
    def frames(self) -> pl.DataFrame:
        """The frame table with the analysis' columns (``frames.parquet``)."""
        from ftlog.export.tables import frame_table

        return pl.DataFrame(frame_table(self.result))

    @property
    def residual(self) -> ResidualStats:
        """The external wrench where no contact was found: RMS |F|, |M| and per axis."""
        return self.result.compensation.residual

    @property
    def warnings(self) -> list[str]:
        """What was wrong with the data, one line each (``ftlog: warning:`` on the CLI)."""
        return self.result.warnings

    @property
    def timings(self) -> dict[str, float]:
        """Seconds per stage."""
        return self.result.timings_s

    def save(
        self, out_dir: str | Path, rrd: bool = True, figures: bool = False
    ) -> list[Path] | list[str]:
        """Write what ``ftlog analyze --out out_dir`` writes (``figures``: with
        ``--figures``); returns the paths (the URLs, for a URL: each object whole or not at
        all).

        Examples
        --------
        >>> import tempfile, ftlog
        >>> with tempfile.TemporaryDirectory() as d:
        ...     sorted(p.name for p in ftlog.analyze("fixtures/paper_exp1.mcap").save(d, rrd=False))
        ['errors.csv', 'events.csv', 'frames.parquet', 'report.md']
        """
        from ftlog.export.session import write_outputs
        from ftlog.storage.url import is_url

        if is_url(out_dir):
            from ftlog.storage.outputs import output_dir
            from ftlog.storage.url import join

            with output_dir(out_dir) as local:
                written = write_outputs(self.result, local, rrd, figures)
            return [join(str(out_dir), *p.relative_to(local).parts) for p in written]
        return write_outputs(self.result, Path(out_dir), rrd, figures)

    def plot(self, out_dir: str | Path | None = None) -> list[Any]:
        """The report's figures as matplotlib figures (written as PNG into ``out_dir``
        when given): see :func:`ftlog.export.figures.figures`.

        Examples
        --------
        >>> import ftlog
        >>> figs = ftlog.analyze("fixtures/paper_exp1.mcap").plot()
        >>> len(figs), figs[0].axes[0].get_ylabel()
        (5, '|F_ext| (N)')
        >>> import matplotlib.pyplot as plt; plt.close("all")
        """
        from ftlog.export.figures import figures

        figs: list[Any] = figures(self.result, None if out_dir is None else Path(out_dir))
        return figs


@_takes(NAMES)
def analyze(
    path: Paths,
    *,
    progress: Progress | None = None,
    storage_option: StorageOption = None,
    **options: Any,
) -> Analysis:
    """Analyze one session, as ``ftlog analyze`` does: each of its options is a keyword of
    the flag's name (``--on-threshold 3`` is ``on_threshold=3``, ``--bias first`` is
    ``bias="first"``, a repeatable flag's values a list or a dict), which takes the flag's
    text too (``bias_window="0:1.5"``, ``payload="none"``).

    Parameters
    ----------
    path : a recording, several files of one session, or a folder of them
    {options}
    progress : callable, optional
        Called with a short line at each stage.

    Returns
    -------
    Analysis

    Examples
    --------
    >>> import ftlog, polars as pl
    >>> a = ftlog.analyze("fixtures/moving_6dof.mcap", package_path=["fixtures/share"])
    >>> len(a.events), bool(a.events["localized"].all())
    (9, True)
    >>> a.errors["pos_err_m"].median() < 0.002
    True
    >>> a.events.filter(pl.col("peak_force_n") > 85)["link"].to_list()
    ['wrist_1_link', 'wrist_3_link', 'forearm_link', 'wrist_2_link', 'upper_arm_link']
    """
    opts = analyze_options(_renamed(options))
    with using(_storage(storage_option)):
        return Analysis(_analyze(path, opts, progress))


@_takes(IDENTIFY)
def identify(
    paths: list[str | Path],
    *,
    out: str | Path | None = None,
    max_frames: int | None = None,
    prior_mass: float | None = None,
    prior_com: float | None = None,
    progress: Progress | None = None,
    storage_option: StorageOption = None,
    **options: Any,
) -> Any:
    """Identify the robot from its sessions, as ``ftlog identify`` does; with ``out`` (a
    ``.urdf`` path) the identified URDF, ``.params.csv`` and ``.md`` are written.

    Parameters
    ----------
    paths : recordings of one robot and sensor
    {options}
    out : str or Path, optional
        The identified ``.urdf`` to write.
    max_frames, prior_mass, prior_com : optional
        As ``ftlog identify``'s options of the same names (default: theirs).
    progress : callable, optional
        Called with a short line at each stage.

    Returns
    -------
    ftlog.identification.Identification
        ``.model`` the identified model, ``.fit`` the base parameters and their covariance.

    Examples
    --------
    >>> import ftlog
    >>> ident = ftlog.identify(["fixtures/calib_6dof_err.mcap"])
    >>> len(ident.fit.beta)
    40
    """
    from ftlog.identification import IdentifySettings, identify_sessions
    from ftlog.storage.outputs import output_file
    from ftlog.storage.url import is_url

    opts = analyze_options(_renamed(options), IDENTIFY)
    given: dict[str, Any] = {
        "max_frames": max_frames,
        "prior_mass": prior_mass,
        "prior_com_m": prior_com,
    }
    st = IdentifySettings(**{k: v for k, v in given.items() if v is not None})
    sources = [str(p) if is_url(p) else Path(p) for p in paths]
    with using(_storage(storage_option)):
        ident, _ = identify_sessions(sources, opts, st, progress)
        if out is not None:
            from ftlog.export.identified import write_identification

            with output_file(out) as local:
                write_identification(ident, local)
    return ident


@_takes(NAMES)
def batch(
    inputs: list[str | Path],
    out: str | Path,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    rrd: bool = True,
    figures: bool = False,
    progress: Progress | None = None,
    storage_option: StorageOption = None,
    **options: Any,
) -> Any:
    """Analyze many sessions into ``out/<stem>/`` and write the fleet report, as ``ftlog
    batch`` does, with the options of :func:`analyze` (a rerun with the same options skips
    the sessions the CLI's batch did, and the other way round).

    Parameters
    ----------
    inputs : sessions, or folders of them
    out : the output folder
    {options}
    jobs : int, optional
        Worker processes (default: the core count).
    scheduler : str, optional
        A Dask scheduler, ``tcp://host:8786``, instead of local processes.
    rrd, figures : bool
        Write each session's rerun recording (``--no-rrd``: False), its report's figures.
    progress : callable, optional
        Called with a short line per session.

    Returns
    -------
    ftlog.fleet.BatchResult
        ``.summaries`` (one dict per session), ``.ran``, ``.skipped``, ``.failed``.

    Examples
    --------
    >>> import tempfile, ftlog
    >>> with tempfile.TemporaryDirectory() as d:
    ...     res = ftlog.batch(
    ...         ["fixtures/paper_exp2_p01.mcap", "fixtures/paper_exp2_p02.mcap"], d, jobs=1,
    ...         rrd=False,
    ...     )
    >>> sorted(res.ran), len(res.failed)
    (['paper_exp2_p01', 'paper_exp2_p02'], 0)
    """
    from ftlog.fleet import batch_options, run_batch
    from ftlog.storage.url import is_url

    opts = batch_options(settings(_renamed(options)), rrd, figures)
    with using(_storage(storage_option)):
        return run_batch(
            inputs,
            out if is_url(out) else Path(out),
            opts,
            jobs,
            scheduler,
            progress=progress,
            storage=storage_options(),
        )


def simulate(scenario: str, out: str | Path, **options: Any) -> dict[str, Any]:
    """Write a simulated session (the ``sim`` extra), as ``ftlog simulate`` does; returns its
    ground truth (``schemas/ground_truth.json``). ``options``: ``seed``, ``duration_s``,
    ``wrench_hz``, ``joint_hz``, ``joint_noise_rad``, ``joint_velocities``,
    ``clock_offset_s``, ``layout``, ``motion``, ``tool_mass``, ``urdf_tool_mass``…

    Examples
    --------
    >>> import tempfile, ftlog
    >>> with tempfile.TemporaryDirectory() as d:
    ...     truth = ftlog.simulate("moving-6dof", f"{d}/s.mcap", duration_s=8.0, wrench_hz=100.0)
    >>> len(truth["contacts"]), truth["wrench_hz"]
    (1, 100.0)
    """
    from ftlog.sim.scenarios import PAPER_SCENARIOS, run_scenario

    if scenario in PAPER_SCENARIOS:
        from ftlog.paper.experiments import simulate_paper

        paths = simulate_paper(scenario, Path(out), **options)
        return {"sessions": [str(p) for p in paths]}
    return run_scenario(scenario, Path(out), **options)
