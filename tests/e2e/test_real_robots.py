"""Real robots' recordings as they come (issue 34): joints without names or stamps, positions
and velocities on two topics, an estimated external wrench in a frame neither the URDF nor
TF knows, a sensor with nothing beyond it, and exit codes that mean what they say.

The Franka-style session and its plain twin are the same simulation (one seed: the same
motion, contacts and noise), written as Franka's state controller records it (``franka-state``:
``F_ext`` external in ``panda_K``, the arm's positions and velocities on two unnamed topics
stamped 0, the fingers not published) and as a raw sensor at the flange would.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import polars as pl
import pytest

import ftlog
from ftlog.cli.main import main
from ftlog.metrics.score import load_truth
from ftlog.sim.layout import FRANKA_K_RPY, FRANKA_K_XYZ
from tests.conftest import DATA, ROOT

MOVING = ROOT / "fixtures" / "moving_6dof.mcap"
FREE = ROOT / "fixtures" / "free_6dof.mcap"
PANDA = DATA / "panda.urdf"
HELD = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
POSE = ",".join(f"{v!r}" for v in (*FRANKA_K_XYZ, *FRANKA_K_RPY))
FIXED = [a for j, v in HELD.items() for a in ("--fixed-joint", f"{j}={v}")]


@pytest.fixture(scope="module")
def panda(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The two recordings of one Panda session (10 s, contacts on the hand and fingers),
    analyzed from the CLI."""
    d = tmp_path_factory.mktemp("panda")
    common: dict[str, Any] = {
        "robot_urdf": PANDA,
        "sensor_link": "panda_link8",
        "held_joints": HELD,
        "duration_s": 10.0,
        "seed": 3,
        "package_paths": [DATA],
    }
    truth = ftlog.simulate("any-robot", d / "plain.mcap", **common)
    ftlog.simulate(
        "any-robot", d / "franka.mcap", layout="franka-state", wrench_kind="external", **common
    )
    out: dict[str, Any] = {"dir": d, "truth": truth}
    rc = main(["analyze", str(d / "plain.mcap"), "--out", str(d / "o_plain"), "--no-rrd", "-q"])
    out["plain_rc"], out["plain"] = rc, pl.read_csv(d / "o_plain" / "events.csv")
    return out


def _franka(
    panda: dict[str, Any], capsys: pytest.CaptureFixture[str], *extra: str
) -> tuple[int, str, Path]:
    d = panda["dir"]
    out = d / f"o_franka_{len(extra)}"
    argv = [
        "analyze",
        str(d / "franka.mcap"),
        "--urdf",
        str(PANDA),
        "--wrench-kind",
        "external",
        "--sensor-frame",
        "panda_link8",
        "--sensor-pose",
        POSE,
        *FIXED,
        "--out",
        str(out),
        "--no-rrd",
        "-q",
        *extra,
    ]
    rc = main(argv)
    return rc, capsys.readouterr().err, out


def test_franka_session_gives_the_plain_sessions_events_and_points(
    panda: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    rc, err, out = _franka(panda, capsys)
    plain, franka = panda["plain"], pl.read_csv(out / "events.csv")
    assert panda["plain_rc"] == 0
    n = len(panda["truth"]["contacts"])
    assert n >= 2 and len(plain) == len(franka) == n
    assert plain["link"].to_list() == franka["link"].to_list()
    assert franka["localized"].all()
    # the same frames: the detection runs on the same residual, less the model's error
    assert (plain["t_start_ns"] - franka["t_start_ns"]).abs().max() <= 2_000_000
    for c in ("px_m", "py_m", "pz_m"):  # the same points (within 1 mm; measured 1 µm)
        assert (plain[c] - franka[c]).abs().max() < 1e-3
    # the warnings a user must read (no stamps, unnamed positions) and the notes
    assert rc == 3
    assert (
        "/franka_state_controller/joint_position: 5000 of 5000 messages are stamped 0 (an "
        "empty header): timed by their log time instead"
    ) in err
    assert (
        "/franka_state_controller/joint_position: 7 joint positions arrive without names; "
        "mapped in the URDF's movable-joint order (panda_joint1, panda_joint2, panda_joint3, "
        "panda_joint4, panda_joint5, panda_joint6, panda_joint7)"
    ) in err
    assert (
        "ftlog: note: joint positions from /franka_state_controller/joint_position and "
        "velocities from /franka_state_controller/joint_velocity joined (5000 of 5000 "
        "messages paired within 0.02 ms; --joints-topic to use one alone)"
    ) in err
    report = (out / "report.md").read_text()
    assert "- wrench kind: external" in report
    assert "the wrench's frame `panda_K` placed by --sensor-pose in link `panda_link8`" in report
    assert "- velocities: message" in report  # joined, not differentiated


def test_franka_session_in_blocks_gives_the_same_events(
    panda: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    _, _, whole = _franka(panda, capsys)
    rc, _, out = _franka(panda, capsys, "--block-seconds", "3")
    assert rc == 3
    a, b = pl.read_csv(whole / "events.csv"), pl.read_csv(out / "events.csv")
    assert a.select("t_start_ns", "link").equals(b.select("t_start_ns", "link"))
    assert "- velocities: message" in (out / "report.md").read_text()


def test_unnamed_positions_need_the_fingers_held(
    panda: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    d = panda["dir"]
    argv = ["analyze", str(d / "franka.mcap"), "--urdf", str(PANDA), "--wrench-kind"]
    argv += ["external", "--sensor-frame", "panda_link8", "--out", str(d / "x"), "-q"]
    assert main(argv) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "ftlog: error: /franka_state_controller/joint_position: messages carry 7 positions and "
        "no joint names, and the URDF has 9 movable joints not held by --fixed-joint "
        "(panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, "
        "panda_joint7, panda_finger_joint1, panda_finger_joint2); they cannot be mapped: hold "
        "the joints the recording does not carry with --fixed-joint NAME=VALUE, or record the "
        "names"
    )


def test_info_flags_what_would_stop_analyze(
    panda: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", "--json", str(panda["dir"] / "franka.mcap")]) == 0
    quality = json.loads(capsys.readouterr().out)["quality"]
    assert quality == [
        "several JointState topics: /franka_state_controller/joint_position (5000 messages: 7 "
        "positions, no velocities, no names); /franka_state_controller/joint_velocity (5000 "
        "messages: 0 positions, 7 velocities, no names); analyze joins a positions-only and a "
        "velocities-only topic of the same joints, else choose one with --joints-topic",
        "/franka_state_controller/joint_position: 5000 messages carry positions without joint "
        "names: analyze maps them onto the URDF's movable joints in order (those not held by "
        "--fixed-joint)",
        "/franka_state_controller/joint_position: 5000 messages stamped 0: timed by their log time",
        "/franka_state_controller/joint_velocity: 5000 messages stamped 0: timed by their log time",
        "/franka_state_controller/F_ext: frame `panda_K` is neither a link of the recorded "
        "description nor a TF frame: give --sensor-frame LINK (and --sensor-pose)",
    ]
    assert main(["info", str(panda["dir"] / "franka.mcap")]) == 0
    assert "  check: /franka_state_controller/F_ext: frame `panda_K`" in capsys.readouterr().out
    assert main(["info", "--json", str(MOVING)]) == 0
    assert json.loads(capsys.readouterr().out)["quality"] == []


def _mcap(path: Path, messages: list[tuple[str, str, dict[str, Any]]]) -> Path:
    """A small ROS 2 MCAP of ``(topic, type, message)`` rows, 2 ms apart (mcap's writer)."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with open(path, "wb") as fh:
        w = Writer(fh)
        schemas: dict[str, Any] = {}
        for k, (topic, typ, msg) in enumerate(messages):
            if typ not in schemas:
                schemas[typ] = w.register_msgdef(typ, ts.generate_msgdef(typ, ros_version=2)[0])
            t = 1_000_000_000 + 2_000_000 * k
            w.write_message(topic, schemas[typ], msg, log_time=t, publish_time=t)
        w.finish()  # type: ignore[no-untyped-call]
    return path


def _wrench(k: int) -> dict[str, Any]:
    stamp = {"sec": 1, "nanosec": 2_000_000 * k}
    return {
        "header": {"stamp": stamp, "frame_id": "ft_sensor"},
        "wrench": {"force": {"x": 0.0, "y": 0.0, "z": 1.0}, "torque": {"x": 0.0, "y": 0.0, "z": 0}},
    }


def _joints(k: int, q: list[float], dq: list[float], names: list[str]) -> dict[str, Any]:
    stamp = {"sec": 1, "nanosec": 2_000_000 * k}
    return {
        "header": {"stamp": stamp, "frame_id": ""},
        "name": names,
        "position": q,
        "velocity": dq,
        "effort": [],
    }


def test_several_joint_topics_that_cannot_be_joined(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    msgs = []
    for k in range(20):
        msgs.append(("/ft/wrench", "geometry_msgs/msg/WrenchStamped", _wrench(k)))
        msgs.append(
            ("/arm/joint_states", "sensor_msgs/msg/JointState", _joints(k, [0.1], [0], ["a"]))
        )
        msgs.append(
            ("/hand/joint_states", "sensor_msgs/msg/JointState", _joints(k, [0.2], [], ["b"]))
        )
    path = _mcap(tmp_path / "two.mcap", msgs)
    assert main(["analyze", str(path), "--out", str(tmp_path / "o"), "-q"]) == 1
    assert capsys.readouterr().err.strip() == (
        "ftlog: error: several JointState topics: /arm/joint_states (20 messages: 1 positions, 1 "
        "velocities, 1 names); /hand/joint_states (20 messages: 1 positions, no velocities, 1 "
        "names); choose one with --joints-topic (ftlog joins two only when one carries the "
        "positions and the other the velocities of the same joints at the same instants)"
    )


def test_no_joint_state_topic_says_what_the_recording_holds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    msgs = [("/ft/wrench", "geometry_msgs/msg/WrenchStamped", _wrench(k)) for k in range(5)]
    path = _mcap(tmp_path / "w.mcap", msgs)
    assert main(["analyze", str(path), "--out", str(tmp_path / "o"), "-q"]) == 1
    assert capsys.readouterr().err.strip() == (
        "ftlog: error: the recording has no sensor_msgs/JointState topic: ftlog needs the "
        "joints' positions (it holds: /ft/wrench (geometry_msgs/msg/WrenchStamped))"
    )
    assert main(["info", "--json", str(path)]) == 0
    quality = json.loads(capsys.readouterr().out)["quality"]
    assert quality[0] == "no sensor_msgs/JointState topic: analyze needs the joints' positions"


@pytest.mark.parametrize(
    ("session", "sensor", "expect"),
    [
        (MOVING, "tool0", "beyond"),  # the last link: nothing beyond it
        (FREE, "tool0", "beyond"),  # the same, no event
        (MOVING, "ee_link", "beyond"),  # a link with no mass beyond it
        (MOVING, "base_link", "ok"),  # the base: the whole arm beyond
        (FREE, "world", "ok"),  # the URDF's root, above the sensor
    ],
)
def test_any_sensor_link_never_an_internal_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], session: Path, sensor: str, expect: str
) -> None:
    out = tmp_path / "o"
    argv = ["analyze", str(session), "--sensor-frame", sensor, "--out", str(out), "--no-rrd"]
    rc = main([*argv, "--no-identify"])  # (identification is not what is tested here)
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err
    assert rc in (0, 3)
    events = pl.read_csv(out / "events.csv")
    if expect == "beyond":
        assert (
            f"ftlog: note: the URDF has nothing beyond the sensor link `{sensor}` (no link with "
            "a mass or shape): contacts are reported on its side, at the point their lines of "
            "action meet in its frame; describe the tool in the URDF to have them placed on its "
            "surface"
        ) in err
        assert set(events["link"].drop_nulls().to_list()) <= {sensor}
        # a base sensor's readings taken for a wrist's: the model cannot explain them
        assert rc == 3
        assert "ftlog: warning: the model in use leaves a collision-free residual of" in err
        assert "the robot's own load is not explained" in err
        report = (out / "report.md").read_text()
        first = report.index("## What this analysis could detect")
        assert first < report.index("## Session")
        assert "**the robot's own load is not explained**" in report
    if session == FREE:
        assert events.is_empty() or expect == "beyond"


def test_a_contact_beyond_the_sensor_is_on_its_side(tmp_path: Path) -> None:
    """The wrist probe's sensor with the probe taken out of the URDF (its mass given as
    ``--payload``): the contacts are put on the sensor link's side, where their lines of
    action meet (the probe's surface points)."""
    text = (ROOT / "ftlog" / "data" / "ur5_wrist_probe.urdf").read_text()
    start = text.index('<joint name="probe_mount"') if '"probe_mount"' in text else -1
    if start < 0:
        pytest.skip("the wrist probe's URDF changed")
    end = text.index("</link>", text.index('<link name="probe"')) + len("</link>")
    bare = tmp_path / "bare.urdf"
    bare.write_text(text[:start] + text[end:])
    out = tmp_path / "o"
    rc = main(
        [
            "analyze",
            str(ROOT / "fixtures" / "wrist_probe.mcap"),
            "--urdf",
            str(bare),
            "--payload",  # the probe's mass, as a point at its centre (sensor frame)
            "0.35,0,0,0.095",
            "--out",
            str(out),
            "--no-rrd",
            "-q",
        ]
    )
    assert rc in (0, 3)
    ev = pl.read_csv(out / "events.csv")
    rec = ftlog.read(ROOT / "fixtures" / "wrist_probe.mcap").recording
    truth = load_truth(rec.metadata)
    assert truth is not None and len(ev) >= len(truth["contacts"]) - 1
    loc = ev.filter(pl.col("localized"))
    assert len(loc) >= 1 and set(loc["link"].to_list()) == {"ft_wrist"}
    assert (loc["note"].str.starts_with("beyond the sensor")).all()
    # where the lines meet: each localized point is a true contact point (within 5 mm)
    pts = [c["p_sensor_m"] for c in truth["contacts"]]
    for row in loc.iter_rows(named=True):
        p = (row["px_m"], row["py_m"], row["pz_m"])
        assert min(math.dist(p, q) for q in pts) < 5e-3


def test_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The README's list: 0 for a clean recording with default options (its notes
    included), 1 for an error, 2 for a usage error; 3 (warnings: data loss, what the user
    must act on) is held by the tests above (Franka's unstamped, unnamed joints; a residual
    the model does not explain)."""
    rc = main(["analyze", str(MOVING), "--out", str(tmp_path / "o"), "--no-rrd"])
    err = capsys.readouterr().err
    assert rc == 0 and "ftlog: warning" not in err
    missing = tmp_path / "missing.mcap"
    assert main(["analyze", str(missing), "--out", str(tmp_path / "x"), "-q"]) == 1
    assert capsys.readouterr().err == f"ftlog: error: {missing}: no such file\n"
    with pytest.raises(SystemExit) as exc:
        main(["analyze", str(MOVING), "--wrench-kind", "estimated"])
    assert exc.value.code == 2
