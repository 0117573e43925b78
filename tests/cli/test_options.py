"""The analysis options' one schema (issue 37): the CLI's flags are the API's keywords, and
both give the same ``AnalyzeOptions`` and the same batch settings (resume keys)."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import ftlog
from ftlog import api, fleet
from ftlog.cli.main import build_parser, main
from ftlog.errors import FtlogError
from ftlog.export import session as export_session
from ftlog.fleet import options_key
from ftlog.option_schema import NAMES, OPTIONS, namespace_values, settings
from ftlog.options import AnalyzeOptions
from tests.conftest import ROOT

MOVING = ROOT / "fixtures" / "moving_6dof.mcap"


class _StopError(Exception):
    """Raised by a stand-in, once it has what it was handed."""


def _handed(
    monkeypatch: pytest.MonkeyPatch, target: object, name: str, at: int, run: Callable[[], Any]
) -> Any:
    """What ``run`` hands ``target.name`` as its argument ``at`` (the call stops there)."""
    got = []

    def stand_in(*args: Any, **kw: Any) -> None:
        got.append(args[at])
        raise _StopError

    monkeypatch.setattr(target, name, stand_in)
    monkeypatch.setenv("FTLOG_DEBUG", "1")  # main() lets the stand-in's exception through
    with pytest.raises(_StopError):
        run()
    return got[0]


def _through_cli(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, argv: list[str]
) -> AnalyzeOptions:
    """The options ``ftlog analyze MOVING argv…`` hands the analysis."""
    argv = ["analyze", str(MOVING), "--out", str(tmp_path / "o"), "-q", *argv]
    opts: AnalyzeOptions = _handed(monkeypatch, export_session, "analyze_to", 2, lambda: main(argv))
    return opts


def _through_api(monkeypatch: pytest.MonkeyPatch, **kw: Any) -> AnalyzeOptions:
    """The options ``ftlog.analyze(MOVING, **kw)`` hands the analysis."""
    opts: AnalyzeOptions = _handed(
        monkeypatch, api, "_analyze", 1, lambda: ftlog.analyze(MOVING, **kw)
    )
    return opts


EVERY = [
    "--urdf",
    "r.urdf",
    "--xacro-arg",
    "arm:=ur5",
    "--package-path",
    "fixtures/share",
    "--package-path",
    "tests/data",
    "--wrench-topic",
    "/w",
    "--joints-topic",
    "/j",
    "--sensor-frame",
    "/ft",
    "--fixed-joint",
    "a=0.5",
    "--fixed-joint",
    "b=-1",
    "--joint-prefix",
    "left_",
    "--bias",
    "first",
    "--bias-window",
    "0.5:2",
    "--on-threshold",
    "3",
    "--off-threshold",
    "1.5",
    "--min-duration",
    "0.05",
    "--merge-gap",
    "0.4",
    "--accel-window",
    "0.05",
    "--payload",
    "0.4,0,0,0.05",
    "--method",
    "paper",
    "--paper-pairs",
    "adjacent",
    "--no-identify",
    "--shape-tolerance",
    "0.001",
    "--time-offset",
    "0.01",
    "--wrench-scale=-1,-1",
    "--wrench-kind",
    "external",
    "--sensor-pose=0,0,0.1,0,0,1.5",
]
EVERY_KW: dict[str, Any] = {
    "urdf": "r.urdf",
    "xacro_arg": {"arm": "ur5"},
    "package_path": ["fixtures/share", Path("tests/data")],
    "wrench_topic": "/w",
    "joints_topic": "/j",
    "sensor_frame": "/ft",
    "fixed_joint": {"a": 0.5, "b": -1},
    "joint_prefix": "left_",
    "bias": "first",
    "bias_window": (0.5, 2.0),
    "on_threshold": 3,
    "off_threshold": 1.5,
    "min_duration": 0.05,
    "merge_gap": 0.4,
    "accel_window": 0.05,
    "payload": (0.4, 0, 0, 0.05),
    "method": "paper",
    "paper_pairs": "adjacent",
    "identify": False,
    "shape_tolerance": 0.001,
    "time_offset": 0.01,
    "wrench_scale": (-1, -1),
    "wrench_kind": "external",
    "sensor_pose": (0, 0, 0.1, 0, 0, 1.5),
}


@pytest.mark.parametrize(
    ("argv", "kw"),
    [
        ([], {}),
        (EVERY, EVERY_KW),
        (["--payload", "none", "--identify"], {"payload": "none", "identify": True}),
        # the API takes the flags' text too
        (
            ["--bias-window", "0.5:2", "--fixed-joint", "a=0.5", "--time-offset", "auto"],
            {"bias_window": "0.5:2", "fixed_joint": "a=0.5", "time_offset": "auto"},
        ),
        (
            ["--wrench-scale=-1,-1", "--payload", "0.4,0,0,0.05", "--package-path", "x"],
            {"wrench_scale": "-1,-1", "payload": "0.4,0,0,0.05", "package_path": ["x"]},
        ),
    ],
)
def test_the_cli_and_the_api_give_the_same_options(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, argv: list[str], kw: dict[str, Any]
) -> None:
    cli = _through_cli(monkeypatch, tmp_path, argv)
    assert _through_api(monkeypatch, **kw) == cli
    if argv is EVERY:  # each option moved the field it names
        fields = {f.split(".")[0] for o in OPTIONS for f in _fields(o.field)}
        default = AnalyzeOptions()
        moved = {f for f in fields if getattr(cli, f) != getattr(default, f)}
        assert moved == fields - {"tool_estimate"}  # (a payload given: the estimate is off)


def _fields(field: str | tuple[str, ...]) -> tuple[str, ...]:
    return field if isinstance(field, tuple) else (field,)


#: command, its arguments, the API's function, the CLI's own destinations, the API's own
#: parameters (the other flags are the function's keywords, and the other way round)
COMMANDS = [
    (
        ["analyze", "s"],
        ftlog.analyze,
        {"command", "session", "out", "no_rrd", "figures", "quiet", "memory_limit"}
        | {"block_seconds"},
        {"path", "progress"},
    ),
    (
        ["batch", "s", "--out", "o"],
        ftlog.batch,
        {"command", "sessions", "no_rrd", "quiet"},
        {"inputs", "rrd", "progress"},
    ),
    (
        ["identify", "s", "--out", "o.urdf"],
        ftlog.identify,
        {"command", "sessions", "quiet"},
        {"paths", "progress"},
    ),
]


@pytest.mark.parametrize(("argv", "fn", "cli_only", "api_only"), COMMANDS)
def test_every_flag_is_a_keyword_of_its_name_and_default(
    argv: list[str], fn: Callable[..., Any], cli_only: set[str], api_only: set[str]
) -> None:
    args = build_parser().parse_args(argv)
    params = inspect.signature(fn).parameters
    assert set(vars(args)) - cli_only == set(params) - api_only
    # the same defaults: the settings of either, untouched, are the same
    defaults = {k: p.default for k, p in params.items() if k in NAMES}
    assert defaults and settings(defaults) == settings(namespace_values(args))
    doc = fn.__doc__ or ""
    for k in set(params) - {"path", "paths", "inputs", "out"}:  # each keyword documented
        assert f"\n    {k} : " in doc or f", {k}" in doc or f"\n    {k}, " in doc, k


def test_read_takes_the_options_of_reading() -> None:
    params = set(inspect.signature(ftlog.read).parameters)
    assert params - {"path", "storage_option"} <= set(NAMES) and "joint_prefix" in params
    with pytest.raises(FtlogError, match=r"^unknown option\(s\): bias$"):
        ftlog.read(MOVING, bias="first")


@pytest.mark.parametrize(
    ("argv", "kw", "key"),
    [  # the keys of 0.1's manifests (before the schema): a rerun still skips their sessions
        ([], {}, "8417e3a6bbaf500092f44380596aca3ef3a3eb98ff341cbb2166c5937e23f947"),
        (EVERY, EVERY_KW, "f5bc4c4c93d83def3a7e42bd3ba4e1d14bf936bef89a4afb0cfb898782d70822"),
        (
            ["--payload", "none", "--identify"],
            {"payload": "none", "identify": True},
            "5a7e1738947021301d8338f3925bba5ca4b8ad033dae8be51def5d53accdcc6b",
        ),
    ],
)
def test_batch_settings_and_their_resume_key(
    monkeypatch: pytest.MonkeyPatch, argv: list[str], kw: dict[str, Any], key: str
) -> None:
    argv = ["batch", "s", "--out", "o", "--no-rrd", "-q", *argv]
    cli = _handed(monkeypatch, fleet, "run_batch", 2, lambda: main(argv))
    assert options_key(cli) == key
    # ftlog.batch hands the same (its numbers as floats, as the CLI parses them: JSON's key
    # of 3 is not that of 3.0)
    via_api = _handed(
        monkeypatch, fleet, "run_batch", 2, lambda: ftlog.batch(["s"], "o", rrd=False, **kw)
    )
    assert via_api == cli and options_key(via_api) == key


def test_the_old_keywords_still_work_with_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    old = {
        "fixed_joints": {"a": 0.5},
        "xacro_args": {"arm": "ur5"},
        "package_paths": ["fixtures/share"],
        "bias_mode": "first",
        "bias_window_s": (0.5, 2.0),
        "accel_window_s": 0.05,
        "time_offset_s": 0.01,
        "shape_tolerance_m": 0.001,
    }
    assert set(old) == set(api.RENAMED)
    with pytest.warns(DeprecationWarning) as record:
        got = _through_api(monkeypatch, **old)
    assert sorted(str(w.message) for w in record) == sorted(
        f"{k}= is deprecated: use {api.RENAMED[k]}= (the name of --"
        f"{api.RENAMED[k].replace('_', '-')})"
        for k in old
    )
    assert got == _through_api(monkeypatch, **{api.RENAMED[k]: v for k, v in old.items()})
    with pytest.raises(FtlogError, match="bias_mode= and bias= are one option"):
        ftlog.analyze(MOVING, bias="first", bias_mode="first")


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"bias_window": "3:1"}, "bias_window: expected 0 <= START < END, got '3:1'"),
        ({"bias": "last"}, "bias: 'last' is not one of 'interpolated', 'first'"),
        ({"payload": "heavy"}, "payload: expected MASS,CX,CY,CZ, got 'heavy'"),
        ({"payload": (1.0, 2.0)}, "payload: not enough values to unpack (expected 4, got 2)"),
        ({"fixed_joint": ["a"]}, "fixed_joint: expected NAME=VALUE (rad or m), got 'a'"),
        ({"no_such": 1, "other": 2}, "unknown option(s): no_such, other"),
        ({"storage_option": ["anon"]}, "storage_option: expected KEY=VALUE, got 'anon'"),
    ],
)
def test_a_bad_api_value_is_one_line(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(FtlogError) as exc:
        ftlog.analyze(MOVING, **kw)
    assert str(exc.value) == message


def test_storage_options_as_the_flag_gives_them() -> None:
    want = {"client_kwargs": {"region_name": "eu"}, "anon": True}
    assert api._storage(["client_kwargs.region_name=eu", "anon=true"]) == want
    assert api._storage({"client_kwargs.region_name": "eu", "anon": True}) == want
    assert api._storage(None) is None
