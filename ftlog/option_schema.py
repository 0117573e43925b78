"""The analysis options, written once: each option's flag, help, parser, default and the
:class:`~ftlog.options.AnalyzeOptions` field(s) it sets.

``ftlog analyze``, ``batch``, ``identify`` and ``convert`` make their arguments from it
(:func:`add_arguments`), the Python API its keywords (:attr:`Option.keyword`, the flag's
name: ``--bias`` is ``bias=``) and their documentation (:func:`docs`), and
:func:`settings` turns the values of either into plain data (JSON: what a batch sends its
workers and keys its manifest with), of which :func:`ftlog.options.from_settings` makes the
``AnalyzeOptions``.

Light on purpose (no numpy): the CLI and the batch process import it.
"""

from __future__ import annotations

import argparse
import math
import textwrap
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ftlog.errors import AnalysisError
from ftlog.storage.url import is_url

METHODS = ("ftlog", "paper")
WRENCH_KINDS = ("measured", "external")


def location(text: str) -> Path | str:
    """A path, or a URL (``s3://bucket/key``, kept as it is: a path would fold its ``//``)."""
    return text if is_url(text) else Path(text)


def positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return v


def _window(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END in seconds, got {text!r}") from None
    if not b > a >= 0:
        raise argparse.ArgumentTypeError(f"expected 0 <= START < END, got {text!r}")
    return a, b


def _payload(text: str) -> tuple[float, float, float, float] | str:
    if text in ("auto", "none"):
        return text
    try:
        m, cx, cy, cz = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MASS,CX,CY,CZ, got {text!r}") from None
    if not m > 0:
        raise argparse.ArgumentTypeError(f"the payload mass must be positive, got {text!r}")
    return m, cx, cy, cz


def _fixed_joint(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        v = float(value)
    except ValueError:
        v = float("nan")
    if not sep or not name or not v == v:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (rad or m), got {text!r}")
    return name, v


def _xacro_arg(text: str) -> tuple[str, str]:
    name, sep, value = text.partition(":=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME:=VALUE, got {text!r}")
    return name, value


def _time_offset(text: str) -> float | None:
    if text == "auto":
        return None
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected auto or seconds, got {text!r}") from None
    if not abs(v) < 3600:
        raise argparse.ArgumentTypeError(f"an offset of {text!r} s is not a clock offset")
    return v


def _wrench_scale(text: str) -> tuple[float, float] | None:
    if text == "auto":
        return None
    f, sep, m = text.partition(",")
    try:
        scale = (float(f), float(m if sep else f))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected auto or FORCE,MOMENT factors (-1,-1; 1,0.001), got {text!r}"
        ) from None
    if not all(math.isfinite(x) for x in scale) or 0.0 in scale:
        raise argparse.ArgumentTypeError(f"factors of {text!r} would not keep the wrench")
    return scale


def _sensor_pose(text: str) -> tuple[float, float, float, float, float, float]:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 6 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(
            f"expected X,Y,Z,ROLL,PITCH,YAW (m and rad, six numbers), got {text!r}"
        )
    return (v[0], v[1], v[2], v[3], v[4], v[5])


def _same(v: Any) -> Any:
    return v


def _float(v: Any) -> float | None:
    return None if v is None else float(v)


def _floats(v: Any) -> tuple[float, ...] | None:
    return None if v is None else tuple(float(x) for x in v)


def _float_values(v: Any) -> dict[str, float]:
    return {name: float(x) for name, x in v}


def _path_text(v: Any) -> str | None:
    return None if v is None else str(v)


def _path_texts(v: Iterable[Any]) -> list[str]:
    return [str(p) for p in v]


def _payload_fields(v: Any) -> tuple[tuple[float, float, float, float] | None, bool]:
    """``--payload`` as (``payload``, ``tool_estimate``): ``auto`` estimates the tool from
    the session, ``none`` keeps the URDF's as it is, (mass, cx, cy, cz) adds that point
    mass."""
    if v == "auto":
        return None, True
    if v == "none":
        return None, False
    m, cx, cy, cz = (float(x) for x in v)
    return (m, cx, cy, cz), True


@dataclass(frozen=True)
class Option:
    """One analysis option: the flag, and what its value sets.

    ``field`` names the :class:`~ftlog.options.AnalyzeOptions` field (``detection.on_n``:
    a field of its :class:`~ftlog.detect.events.DetectionSettings`), or the fields, which
    ``store`` then gives one value each; ``store`` makes the value plain data (JSON)."""

    flag: str
    field: str | tuple[str, ...]
    help: str
    #: the value's Python type, for the API's documentation
    kind: str = "str"
    #: the parser of the flag's text (argparse's ``type``; the API reads a string with it)
    parse: Callable[[str], Any] | None = None
    default: Any = None
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    #: repeatable: the value is the list of the values given (``action="append"``)
    repeat: bool = False
    store: Callable[[Any], Any] = _same
    #: the flag that sets False, and its help: with it the option is True, False or None
    negation: tuple[str, str] | None = None

    @property
    def keyword(self) -> str:
        """The API's keyword (and argparse's ``dest``): the flag's name, ``_`` for ``-``."""
        return self.flag.removeprefix("--").replace("-", "_")

    def entries(self, v: Any) -> list[tuple[str, Any]]:
        """The settings (field, plain value) of the value ``v``, as the parsed flag gives
        it or as the API takes it: a string is read by the flag's parser, a repeatable
        option's items are a list (or a dict), None is the default.

        Raises
        ------
        AnalysisError
            For a value the flag would refuse.
        """
        try:
            stored = self.store(self._value(v))
        except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
            raise AnalysisError(f"{self.keyword}: {exc}") from None
        if isinstance(self.field, tuple):
            return list(zip(self.field, stored, strict=True))
        return [(self.field, stored)]

    def _value(self, v: Any) -> Any:
        if v is None:
            v = self.default
        if self.repeat:
            items = v.items() if isinstance(v, Mapping) else v
            items = [items] if isinstance(items, (str, Path)) else list(items)
            return [self._parsed(x) for x in items]
        v = self._parsed(v)
        if self.choices and v not in self.choices:
            raise AnalysisError(
                f"{self.keyword}: {v!r} is not one of {', '.join(map(repr, self.choices))}"
            )
        return v

    def _parsed(self, v: Any) -> Any:
        return self.parse(v) if self.parse is not None and isinstance(v, str) else v


#: ``ftlog analyze``'s options, in the order of its ``--help``
OPTIONS: tuple[Option, ...] = (
    Option(
        "--urdf",
        "urdf",
        "robot model, URDF or xacro (.urdf.xacro, .xacro; wins over /robot_description)",
        "str or Path",
        location,
        store=_path_text,
    ),
    Option(
        "--xacro-arg",
        "xacro_args",
        "an argument of a xacro --urdf; repeatable",
        "dict of str to str (or NAME:=VALUE strings)",
        _xacro_arg,
        (),
        metavar="NAME:=VALUE",
        repeat=True,
        store=dict,
    ),
    Option(
        "--package-path",
        "package_paths",
        "a folder holding ROS packages, for package:// and $(find) (or a URL: its "
        "descriptions, meshes and package.xml copied); repeatable, before ROS_PACKAGE_PATH",
        "list of str or Path",
        location,
        (),
        metavar="DIR",
        repeat=True,
        store=_path_texts,
    ),
    Option("--wrench-topic", "wrench_topic", "WrenchStamped topic (default: the only one)"),
    Option("--joints-topic", "joints_topic", "JointState topic (default: the only one)"),
    Option("--sensor-frame", "sensor_frame", "URDF link of the sensor (default: header.frame_id)"),
    Option(
        "--fixed-joint",
        "fixed_joints",
        "a URDF joint the recording does not carry, held at VALUE (rad or m); repeatable",
        "dict of str to float (or NAME=VALUE strings)",
        _fixed_joint,
        (),
        metavar="NAME=VALUE",
        repeat=True,
        store=_float_values,
    ),
    Option(
        "--joint-prefix",
        "joint_prefix",
        "the prefix the recording's joint names carry beyond the URDF's (a driver's "
        "tf_prefix), where several do (two arms on one topic); a single one is found alone",
        metavar="PREFIX",
    ),
    Option(
        "--bias",
        "bias_mode",
        "tare from every rest window, interpolated in time (default), or "
        "from the first only (the paper)",
        default="interpolated",
        choices=("interpolated", "first"),
    ),
    Option(
        "--bias-window",
        "bias_window_s",
        "tare window, seconds from the session start (robot at rest, free)",
        "(start, end) in s, or 'START:END'",
        _window,
        metavar="START:END",
        store=_floats,
    ),
    Option(
        "--on-threshold",
        "detection.on_n",
        "detection on level, N (default: from the noise)",
        "float",
        positive,
        metavar="N",
        store=_float,
    ),
    Option(
        "--off-threshold",
        "detection.off_n",
        "detection off level, N (default: half the on level)",
        "float",
        positive,
        metavar="N",
        store=_float,
    ),
    Option(
        "--min-duration",
        "detection.min_duration_s",
        "shortest event, s (default 0.02)",
        "float",
        positive,
        0.02,
        metavar="S",
        store=_float,
    ),
    Option(
        "--merge-gap",
        "detection.merge_s",
        "events closer than this merge into one contact, s (default 0.2)",
        "float",
        positive,
        0.2,
        metavar="S",
        store=_float,
    ),
    Option(
        "--accel-window",
        "accel_window_s",
        "a fixed Savitzky–Golay window for accelerations, s (default: each joint's "
        "order and window chosen from its own noise and motion)",
        "float",
        positive,
        metavar="S",
        store=_float,
    ),
    Option(
        "--payload",
        ("payload", "tool_estimate"),
        "a tool the URDF does not describe, fixed to the sensor: kg, and its centre of "
        "mass in the sensor frame, m; auto (default): estimated from the session when the "
        "sensor carries a tool only; none: the URDF's as it is",
        "'auto', 'none' or (mass, cx, cy, cz)",
        _payload,
        "auto",
        metavar="MASS,CX,CY,CZ",
        store=_payload_fields,
    ),
    Option(
        "--method",
        "method",
        "localization: ftlog's link-frame least squares (default) or the "
        "paper's projection method with least-error search (Eqs. 5-13)",
        default="ftlog",
        choices=METHODS,
    ),
    Option(
        "--paper-pairs",
        "paper_pairs",
        "--method paper: its least-error search over pairs across the contact, where "
        "their lines are well conditioned (default), or over adjacent frames",
        default="spread",
        choices=("spread", "adjacent"),
    ),
    Option(
        "--identify",
        "identify",
        "identify the robot's inertial parameters, bias and drift on the session "
        "itself before compensating (see ftlog identify); by default this is done when the "
        "nominal model leaves a residual over 3× the sensor's noise and identification "
        "lowers it",
        "bool or None",
        negation=("--no-identify", "compensate with the URDF's model as it is"),
    ),
    Option(
        "--shape-tolerance",
        "shape_tolerance_m",
        "how closely the URDF's boxes, cylinders and spheres follow the real surface, "
        "m (default 0.01: stand-ins; a tool modelled exactly: 0.001); meshes are taken to "
        "within 1.5 mm",
        "float",
        positive,
        0.01,
        metavar="M",
        store=_float,
    ),
    Option(
        "--time-offset",
        "time_offset_s",
        "how far the joint states' clock runs ahead of the wrench's, s; auto (default): "
        "estimated from the free motion and corrected when significant",
        "float, or None or 'auto'",
        _time_offset,
        metavar="auto|S",
        store=_float,
    ),
    Option(
        "--wrench-scale",
        "wrench_scale",
        "factors that make the recorded force and moment the robot's wrench on the "
        "sensor in N and N·m: -1,-1 for a sensor that reports the reaction, 1,0.001 for "
        "moments in N·mm; auto (default): found from the readings against the robot's "
        "predicted load, applied when the motion shows it",
        "(force, moment), or None or 'auto'",
        _wrench_scale,
        metavar="auto|F,M",
        store=_floats,
    ),
    Option(
        "--wrench-kind",
        "wrench_kind",
        "measured (default): a sensor's raw reading, compensated for the robot's own "
        "load; external: an arm's estimate of the external wrench alone (Franka's F_ext, a "
        "UR e-series' /wrench), taken as it is: no prediction, bias tracking and detection "
        "as for a reading, contacts on the links beyond its frame",
        default="measured",
        choices=WRENCH_KINDS,
    ),
    Option(
        "--sensor-pose",
        "sensor_pose",
        "the wrench's frame in the --sensor-frame link (m, rad), for a frame neither "
        "the URDF nor TF knows (Franka's panda_K)",
        "(x, y, z, roll, pitch, yaw)",
        _sensor_pose,
        metavar="X,Y,Z,ROLL,PITCH,YAW",
        store=_floats,
    ),
)
BY_KEYWORD = {o.keyword: o for o in OPTIONS}
NAMES = tuple(BY_KEYWORD)
#: the options ``ftlog identify`` takes
IDENTIFY = (
    "urdf",
    "wrench_topic",
    "joints_topic",
    "sensor_frame",
    "fixed_joint",
    "joint_prefix",
    "payload",
)


def add_arguments(
    parser: argparse.ArgumentParser,
    names: Sequence[str] = NAMES,
    helps: Mapping[str, str | None] | None = None,
) -> None:
    """The options ``names`` as ``parser``'s arguments, in the schema's order; ``helps``:
    a command's own help of some (None: none)."""
    helps = helps or {}
    for o in OPTIONS:
        if o.keyword not in names:
            continue
        text = helps.get(o.keyword, o.help)
        if o.negation is not None:
            group = parser.add_mutually_exclusive_group()
            group.add_argument(
                o.flag, action="store_const", const=True, default=o.default, help=text
            )
            flag, no = o.negation
            group.add_argument(flag, dest=o.keyword, action="store_const", const=False, help=no)
            continue
        kw: dict[str, Any] = {"help": text}
        if o.parse is not None:
            kw["type"] = o.parse
        if o.choices is not None:
            kw["choices"] = o.choices
        if o.metavar is not None:
            kw["metavar"] = o.metavar
        if o.repeat:
            kw.update(action="append", default=list(o.default))
        elif o.default is not None:
            kw["default"] = o.default
        parser.add_argument(o.flag, **kw)


def namespace_values(args: argparse.Namespace) -> dict[str, Any]:
    """The options' values of parsed arguments, by keyword (those the command has)."""
    return {k: getattr(args, k) for k in NAMES if hasattr(args, k)}


def settings(values: Mapping[str, Any], names: Sequence[str] = NAMES) -> dict[str, Any]:
    """The options' values by keyword (parsed arguments, the API's keywords; the missing
    at their defaults) as the plain data of :class:`~ftlog.options.AnalyzeOptions`' fields
    (``detection``: a dict of its fields); JSON, picklable.

    Raises
    ------
    AnalysisError
        For an option not of ``names``, or a value its flag would refuse.
    """
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise AnalysisError(f"unknown option(s): {', '.join(unknown)}")
    out: dict[str, Any] = {}
    for o in OPTIONS:
        for name, v in o.entries(values.get(o.keyword)):
            head, _, leaf = name.rpartition(".")
            (out.setdefault(head, {}) if head else out)[leaf] = v
    return out


def docs(names: Sequence[str] = NAMES) -> str:
    """The options ``names`` as a numpydoc Parameters list (the API's keywords)."""
    lines = []
    for o in OPTIONS:
        if o.keyword not in names:
            continue
        kind = "{" + ", ".join(map(repr, o.choices)) + "}" if o.choices else o.kind
        lines.append(f"{o.keyword} : {kind}, default {o.default!r}")
        text = f"``{o.flag}``: {o.help}"
        if o.negation is not None:
            text += f"; False: ``{o.negation[0]}``, {o.negation[1]}"
        lines += textwrap.wrap(text, 84, initial_indent="    ", subsequent_indent="    ")
    return "\n".join(lines)
