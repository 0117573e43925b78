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

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import polars as pl

from ftlog.contact.localize import LocalizeSettings
from ftlog.detect.events import DetectionSettings
from ftlog.detect.residual import ResidualStats
from ftlog.dynamics.model import RobotModel
from ftlog.engine.analyze import analyze as _analyze
from ftlog.engine.decide import Progress
from ftlog.engine.result import Analysis as _Engine
from ftlog.errors import AnalysisError
from ftlog.io.recording import Recording
from ftlog.io.session import Paths, read_session
from ftlog.options import AnalyzeOptions, parse_payload
from ftlog.robot import session_model, wrench_chooser
from ftlog.timeline.frames import build_frames

__all__ = ["Analysis", "Session", "analyze", "batch", "identify", "read", "simulate"]


def _options(**kw: Any) -> AnalyzeOptions:
    """:class:`AnalyzeOptions` from the keywords of the API functions (the CLI's names)."""
    det = {k: kw.pop(k) for k in list(kw) if k in _DETECTION}
    detection = DetectionSettings(**{_DETECTION[k]: v for k, v in det.items() if v is not None})
    loc = kw.pop("localize", None)
    if kw.get("urdf") is not None:
        kw["urdf"] = Path(kw["urdf"])
    kw["package_paths"] = [Path(p) for p in kw.get("package_paths") or []]
    kw["fixed_joints"] = dict(kw.get("fixed_joints") or {})
    kw["xacro_args"] = dict(kw.get("xacro_args") or {})
    try:
        kw["payload"], kw["tool_estimate"] = parse_payload(kw.pop("payload", "auto"))
    except ValueError as exc:
        raise AnalysisError(str(exc)) from None
    unknown = sorted(set(kw) - set(AnalyzeOptions.__dataclass_fields__))
    if unknown:
        raise AnalysisError(f"unknown option(s): {', '.join(unknown)}")
    return AnalyzeOptions(detection=detection, localize=loc or LocalizeSettings(), **kw)


_DETECTION = {
    "on_threshold": "on_n",
    "off_threshold": "off_n",
    "min_duration": "min_duration_s",
    "merge_gap": "merge_s",
}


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


def read(
    path: Paths,
    *,
    urdf: str | Path | None = None,
    wrench_topic: str | None = None,
    joints_topic: str | None = None,
    sensor_frame: str | None = None,
    fixed_joints: dict[str, float] | None = None,
    xacro_args: dict[str, str] | None = None,
    package_paths: list[str | Path] | None = None,
    accel_window_s: float | None = None,
) -> Session:
    """Read a recording (or one session's files) into the frame table.

    Parameters
    ----------
    path : a recording (MCAP, ROS 1 bag, ROS 2 bag folder), several files of one session,
        or a folder of them
    urdf, wrench_topic, joints_topic, sensor_frame, fixed_joints, xacro_args,
    package_paths, accel_window_s : as the CLI's options of the same names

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
    opts = _options(
        urdf=urdf,
        wrench_topic=wrench_topic,
        joints_topic=joints_topic,
        sensor_frame=sensor_frame,
        fixed_joints=fixed_joints,
        xacro_args=xacro_args,
        package_paths=package_paths,
        accel_window_s=accel_window_s,
    )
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
    DataFrames, and the engine's full result in ``engine``.

    Attributes
    ----------
    engine : ftlog.engine.result.Analysis
        Everything the exporters use (numpy arrays, the model, the bias, the thresholds).
    """

    engine: _Engine
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def events(self) -> pl.DataFrame:
        """One row per event, the columns of ``events.csv`` (``schemas/events.json``)."""
        if "events" not in self._cache:
            from ftlog.export.tables import events_frame

            self._cache["events"] = events_frame(self.engine)
        out: pl.DataFrame = self._cache["events"]
        return out

    @property
    def errors(self) -> pl.DataFrame | None:
        """One row per ground-truth contact (``errors.csv``), or None without ground truth."""
        if "errors" not in self._cache:
            from ftlog.export.tables import errors_frame

            self._cache["errors"] = errors_frame(self.engine)
        out: pl.DataFrame | None = self._cache["errors"]
        return out

    @property
    def frames(self) -> pl.DataFrame:
        """The frame table with the analysis' columns (``frames.parquet``)."""
        from ftlog.export.tables import frame_table

        return pl.DataFrame(frame_table(self.engine))

    @property
    def residual(self) -> ResidualStats:
        """The external wrench where no contact was found: RMS |F|, |M| and per axis."""
        return self.engine.residual

    @property
    def warnings(self) -> list[str]:
        """What was wrong with the data, one line each (``ftlog: warning:`` on the CLI)."""
        return self.engine.warnings

    @property
    def timings(self) -> dict[str, float]:
        """Seconds per stage."""
        return self.engine.timings_s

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
                written = write_outputs(self.engine, local, rrd, figures)
            return [join(str(out_dir), *p.relative_to(local).parts) for p in written]
        return write_outputs(self.engine, Path(out_dir), rrd, figures)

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

        figs: list[Any] = figures(self.engine, None if out_dir is None else Path(out_dir))
        return figs


def analyze(
    path: Paths,
    *,
    urdf: str | Path | None = None,
    wrench_topic: str | None = None,
    joints_topic: str | None = None,
    sensor_frame: str | None = None,
    fixed_joints: dict[str, float] | None = None,
    xacro_args: dict[str, str] | None = None,
    package_paths: list[str | Path] | None = None,
    bias_mode: str = "interpolated",
    bias_window_s: tuple[float, float] | None = None,
    on_threshold: float | None = None,
    off_threshold: float | None = None,
    min_duration: float | None = None,
    merge_gap: float | None = None,
    accel_window_s: float | None = None,
    method: str = "ftlog",
    paper_pairs: str = "spread",
    payload: str | tuple[float, float, float, float] = "auto",
    time_offset_s: float | None = None,
    identify: bool | None = None,
    shape_tolerance_m: float = 0.01,
    wrench_scale: tuple[float, float] | None = None,
    wrench_kind: str = "measured",
    sensor_pose: tuple[float, float, float, float, float, float] | None = None,
    progress: Progress | None = None,
) -> Analysis:
    """Analyze one session, as ``ftlog analyze`` does (every option a keyword of the CLI's
    name: ``--on-threshold`` is ``on_threshold``, ``--payload none`` is ``payload="none"``).

    Parameters
    ----------
    path : a recording, several files of one session, or a folder of them
    progress : callable, optional
        Called with a short line at each stage.

    Returns
    -------
    Analysis

    Examples
    --------
    >>> import ftlog, polars as pl
    >>> a = ftlog.analyze("fixtures/moving_6dof.mcap", package_paths=["fixtures/share"])
    >>> len(a.events), bool(a.events["localized"].all())
    (9, True)
    >>> a.errors["pos_err_m"].median() < 0.002
    True
    >>> a.events.filter(pl.col("peak_force_n") > 85)["link"].to_list()
    ['wrist_1_link', 'wrist_3_link', 'forearm_link', 'wrist_2_link', 'upper_arm_link']
    """
    opts = _options(
        urdf=urdf,
        wrench_topic=wrench_topic,
        joints_topic=joints_topic,
        sensor_frame=sensor_frame,
        fixed_joints=fixed_joints,
        xacro_args=xacro_args,
        package_paths=package_paths,
        bias_mode=bias_mode,
        bias_window_s=bias_window_s,
        on_threshold=on_threshold,
        off_threshold=off_threshold,
        min_duration=min_duration,
        merge_gap=merge_gap,
        accel_window_s=accel_window_s,
        method=method,
        paper_pairs=paper_pairs,
        payload=payload,
        time_offset_s=time_offset_s,
        identify=identify,
        shape_tolerance_m=shape_tolerance_m,
        wrench_scale=wrench_scale,
        wrench_kind=wrench_kind,
        sensor_pose=sensor_pose,
    )
    return Analysis(_analyze(path, opts, progress))


def identify(
    paths: list[str | Path],
    *,
    out: str | Path | None = None,
    urdf: str | Path | None = None,
    sensor_frame: str | None = None,
    payload: tuple[float, float, float, float] | None = None,
    fixed_joints: dict[str, float] | None = None,
    progress: Progress | None = None,
) -> Any:
    """Identify the robot from its sessions, as ``ftlog identify`` does; with ``out`` (a
    ``.urdf`` path) the identified URDF, ``.params.csv`` and ``.md`` are written.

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
    from ftlog.identification import identify_sessions
    from ftlog.storage.outputs import output_file
    from ftlog.storage.url import is_url

    opts = _options(
        urdf=urdf,
        sensor_frame=sensor_frame,
        payload="auto" if payload is None else payload,
        fixed_joints=fixed_joints,
    )
    sources = [str(p) if is_url(p) else Path(p) for p in paths]
    ident, _ = identify_sessions(sources, opts, None, progress)
    if out is not None:
        from ftlog.export.identified import write_identification

        with output_file(out) as local:
            write_identification(ident, local)
    return ident


def batch(
    inputs: list[str | Path],
    out: str | Path,
    *,
    jobs: int | None = None,
    rrd: bool = True,
    progress: Progress | None = None,
    **options: Any,
) -> Any:
    """Analyze many sessions into ``out/<stem>/`` and write the fleet report, as ``ftlog
    batch`` does (``options``: the keywords of :func:`analyze` that are plain data).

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
    from ftlog.fleet import run_batch
    from ftlog.storage.url import is_url

    detection = {_DETECTION[k]: options.pop(k) for k in list(options) if k in _DETECTION}
    opts: dict[str, Any] = {**options, "detection": detection, "rrd": rrd}
    return run_batch(inputs, out if is_url(out) else Path(out), opts, jobs, progress=progress)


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
