"""Recordings laid out the way real robots publish them (#14): every layout of one simulated
session analyzes, from the CLI, to the plain twin's events; the bad inputs that come with
them end in one line and an exit code."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.errors import ModelError
from ftlog.io.recording import JointStream
from ftlog.sim.layout import LAYOUTS
from ftlog.sim.scenarios import bundled_urdf, run_scenario

SEED, DURATION = 5, 10.0


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same session in every layout (a folder for ``split-files``)."""
    root = tmp_path_factory.mktemp("layouts")
    for layout in LAYOUTS:
        out = root / (layout if layout == "split-files" else f"{layout}.mcap")
        run_scenario("moving-6dof", out, seed=SEED, duration_s=DURATION, layout=layout)
    return root


def _path(root: Path, layout: str) -> Path:
    return root / (layout if layout == "split-files" else f"{layout}.mcap")


def _events(root: Path, tmp: Path, layout: str, *extra: str) -> pl.DataFrame:
    out = tmp / layout
    rc = main(["analyze", str(_path(root, layout)), "--out", str(out), "--no-rrd", "-q", *extra])
    assert rc in (0, 3)
    return pl.read_csv(out / "events.csv")


@pytest.fixture(scope="module")
def plain(sessions: Path, tmp_path_factory: pytest.TempPathFactory) -> pl.DataFrame:
    ev = _events(sessions, tmp_path_factory.mktemp("plain"), "plain")
    assert len(ev) >= 2 and ev["localized"].all()
    return ev


def _same(a: pl.DataFrame, b: pl.DataFrame) -> None:
    assert len(a) == len(b)
    assert a["link"].to_list() == b["link"].to_list()
    assert a["t_start_ns"].to_list() == b["t_start_ns"].to_list()
    for c in ("link_px_m", "link_py_m", "link_pz_m", "px_m", "py_m", "pz_m"):
        np.testing.assert_allclose(a[c].to_numpy(), b[c].to_numpy(), atol=1e-6, rtol=0)
    np.testing.assert_allclose(
        a["peak_force_n"].to_numpy(), b["peak_force_n"].to_numpy(), atol=1e-6
    )


@pytest.mark.parametrize(
    ("layout", "extra"),
    [
        ("split-publishers", ()),
        ("shuffled-names", ()),
        ("extra-joints", ()),
        ("empty-names", ()),
        ("tf-frame", ()),
        ("unstamped-wrench", ("--sensor-frame", "ft_sensor")),
        ("two-wrench-topics", ("--wrench-topic", "/ft_sensor/wrench")),
        ("split-files", ()),
        ("wrapped-continuous", ()),
        ("prefixed-names", ()),
        ("slashed-frames", ()),
        ("slashed-frames", ("--sensor-frame", "/ft_sensor")),
        ("reaction-wrench", ()),
        ("reaction-wrench", ("--wrench-scale=-1,-1",)),
        ("moments-in-nmm", ()),
        ("moments-in-nmm", ("--wrench-scale", "1,0.001")),
        ("joint-state-publisher", ()),
        ("joint-state-publisher-fast", ()),
    ],
)
def test_layout_analyzes_to_the_plain_twin(
    sessions: Path, plain: pl.DataFrame, tmp_path: Path, layout: str, extra: tuple[str, ...]
) -> None:
    _same(_events(sessions, tmp_path, layout, *extra), plain)


def test_zero_velocities_analyze_as_no_velocities(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Velocities filled with zeros (``joint_state_publisher`` aggregating a source without
    them) are not the joints': differentiated, the session analyzes as its twin without
    velocities (trusted, they left 10 events, 1 false, none localized, 0.87 N·m)."""
    twin = tmp_path / "nov.mcap"
    run_scenario("moving-6dof", twin, seed=SEED, duration_s=DURATION, joint_velocities=False)
    expected = _events(tmp_path, tmp_path / "twin", "nov")
    rc = main(
        ["analyze", str(_path(sessions, "zero-velocities")), "--out", str(tmp_path / "z"), "-q"]
    )
    assert rc == 3
    assert (
        "ftlog: warning: /joint_states: the messages' velocities (shoulder_pan_joint, "
        "shoulder_lift_joint, elbow_joint, wrist_1_joint…) do not follow their positions "
        "(their integral misses the positions' change by 100% over 0.5 s: zeros, or another "
        "unit?); differentiated from the positions instead\n"
    ) in capsys.readouterr().err
    _same(pl.read_csv(tmp_path / "z" / "events.csv"), expected)
    assert (
        "velocities differentiated (the messages' do not follow their positions)"
        in (tmp_path / "z" / "report.md").read_text()
    )


@pytest.mark.long
def test_a_wrench_convention_is_said_and_can_be_refused(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A reversed reading, and moments in N·mm, are found from the readings against the
    predicted load and said in one line each; ``--wrench-scale 1,1`` takes the recording as
    it is (then nothing fits: every contact comes out unlocalized, as before this check)."""
    said = {}
    for layout in ("reaction-wrench", "moments-in-nmm"):
        rc = main(["analyze", str(_path(sessions, layout)), "--out", str(tmp_path / layout), "-q"])
        assert rc == 3
        said[layout] = [ln for ln in capsys.readouterr().err.splitlines() if "wrench" in ln]
    assert re.fullmatch(
        r"ftlog: warning: the wrench reads the reverse of the robot's load \(the sensor's "
        r"wrench on the robot, not the robot's on the sensor\): its sign reversed \(slopes "
        r"against the predicted load: force -\d\.\d+, moment -\d\.\d+\); --wrench-scale="
        r"-1,-1 says so, 1,1 takes it as recorded",
        said["reaction-wrench"][0],
    ), said
    assert re.fullmatch(
        r"ftlog: warning: the wrench's moments read as if in N·mm: divided by 1000 \(slopes "
        r"against the predicted load: force \d\.\d+, moment \d+\); --wrench-scale=1,0.001 "
        r"says so, 1,1 takes it as recorded",
        said["moments-in-nmm"][0],
    ), said
    report = (tmp_path / "reaction-wrench" / "report.md").read_text()
    assert "- wrench convention: sign reversed (estimated" in report
    ev = _events(sessions, tmp_path / "as-recorded", "reaction-wrench", "--wrench-scale", "1,1")
    assert not ev["localized"].any()
    with pytest.raises(SystemExit) as ex:
        main(["analyze", str(_path(sessions, "plain")), "--wrench-scale", "0,1"])
    assert ex.value.code == 2
    assert capsys.readouterr().err.endswith(
        "ftlog: error: argument --wrench-scale: factors of '0,1' would not keep the wrench\n"
    )


@pytest.mark.long
def test_a_sensor_turned_against_its_urdf_frame_is_said(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sensor mounted turned by 30° about z: the warning says by how much and about which
    axis (the readings are taken as recorded: the URDF is the user's to mend)."""
    rc = main(["analyze", str(_path(sessions, "turned-sensor")), "--out", str(tmp_path), "-q"])
    assert rc == 3
    said = [ln for ln in capsys.readouterr().err.splitlines() if "turned by" in ln]
    m = re.fullmatch(
        r"ftlog: warning: the readings follow the robot's predicted load turned by "
        r"(\d+\.\d)° about \((-?\d\.\d\d), (-?\d\.\d\d), (-?\d\.\d\d)\) in `ft_sensor` "
        r"\(residual \S+ against \S+ unturned, in units of the readings' noise\): is the sensor "
        r"mounted turned against the URDF's frame\? Turn the sensor's joint in the URDF by "
        r"that much",
        said[0] if said else "",
    )
    assert m is not None, said
    assert abs(float(m[1]) - 30.0) < 2.0 and float(m[4]) > 0.99


def test_split_files_named_one_by_one(sessions: Path, plain: pl.DataFrame, tmp_path: Path) -> None:
    folder = sessions / "split-files"
    files = [str(folder / "joints.mcap"), str(folder / "wrench.mcap")]  # any order
    rc = main(["analyze", *files, "--out", str(tmp_path / "o"), "--no-rrd", "-q"])
    assert rc == 0
    _same(pl.read_csv(tmp_path / "o" / "events.csv"), plain)


def test_layout_warnings_are_one_line_each(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(
        ["analyze", str(_path(sessions, "extra-joints")), "--out", str(tmp_path), "--no-rrd", "-q"]
    )
    assert rc == 3
    err = capsys.readouterr().err
    assert (
        "ftlog: warning: /joint_states: joints not in the URDF are ignored: conveyor_joint, "
        "gripper_finger_joint\n"
    ) in err
    rc = main(
        ["analyze", str(_path(sessions, "empty-names")), "--out", str(tmp_path), "--no-rrd", "-q"]
    )
    assert rc == 3
    assert (
        "ftlog: warning: /joint_states: 6 joint positions arrive without names; mapped in the "
        "URDF's movable-joint order (shoulder_pan_joint, shoulder_lift_joint, elbow_joint, "
        "wrist_1_joint, wrist_2_joint, wrist_3_joint)"
    ) in capsys.readouterr().err
    rc = main(
        [
            "analyze",
            str(_path(sessions, "wrapped-continuous")),
            "--out",
            str(tmp_path / "wrapped"),
            "--no-rrd",
            "-q",
        ]
    )
    assert rc == 0  # the way such drivers report: no warning
    report = (tmp_path / "wrapped" / "report.md").read_text()
    assert re.search(
        r"continuous joints reported wrapped \(a turn taken out at each jump of more than π\): "
        r"`shoulder_pan_joint` \d+×, `wrist_3_joint` \d+×",
        report,
    ), report
    main(["analyze", str(_path(sessions, "tf-frame")), "--out", str(tmp_path / "tf"), "-q"])
    report = (tmp_path / "tf" / "report.md").read_text()
    assert "resolved through TF (1 transform(s)) to link `ft_sensor`" in report


@pytest.mark.parametrize(
    ("layout", "args", "message"),
    [
        (
            "unstamped-wrench",
            (),
            "ftlog: error: the wrench on /ft_sensor/wrench names no frame (empty frame_id); name "
            "the sensor link with --sensor-frame (the URDF's links: base_link, shoulder_link, "
            "upper_arm_link, forearm_link, wrist_1_link, wrist_2_link, wrist_3_link, ee_link, "
            "base, tool0, world, ft_sensor); its readings look like a sensor at `ft_sensor` (a "
            "load of 203 N, what the 21 kg it carries weigh)",
        ),
        (
            "two-wrench-topics",
            (),
            "ftlog: error: several wrench topics (/ft_sensor/wrench (frame ft_sensor), "
            "/ft_sensor/wrench_filtered (frame ft_sensor)); choose one with --wrench-topic",
        ),
        (
            "plain",
            ("--urdf", "{no_wrist}"),
            "ftlog: error: the JointState topic /joint_states has no state for URDF joints "
            "gripper_joint; give the matching URDF with --urdf, or hold them with --fixed-joint "
            "NAME=VALUE",
        ),
    ],
)
def test_layout_errors_are_one_line(
    sessions: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    layout: str,
    args: tuple[str, ...],
    message: str,
) -> None:
    extra = _gripper_urdf(tmp_path)
    argv = [a.replace("{no_wrist}", str(extra)) for a in args]
    rc = main(["analyze", str(_path(sessions, layout)), "--out", str(tmp_path), "-q", *argv])
    assert rc == 1
    assert capsys.readouterr().err.strip() == message


def _gripper_urdf(tmp: Path) -> Path:
    """The UR5 with a gripper joint the recording does not carry."""
    text = bundled_urdf("ur5_ft.urdf")
    extra = (
        '<link name="finger"><inertial><mass value="0.1"/><origin xyz="0 0 0.02"/>'
        '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>'
        '<joint name="gripper_joint" type="prismatic"><parent link="tool0"/>'
        '<child link="finger"/><axis xyz="1 0 0"/>'
        '<limit lower="0" upper="0.04" effort="10" velocity="0.1"/></joint>'
    )
    p = tmp / "ur5_gripper.urdf"
    p.write_text(text.replace("</robot>", extra + "</robot>"))
    return p


def test_fixed_joint_holds_a_joint_the_recording_lacks(
    sessions: Path, plain: pl.DataFrame, tmp_path: Path
) -> None:
    urdf = _gripper_urdf(tmp_path)
    out = tmp_path / "o"
    rc = main(
        [
            "analyze",
            str(_path(sessions, "plain")),
            "--urdf",
            str(urdf),
            "--fixed-joint",
            "gripper_joint=0.02",
            "--out",
            str(out),
            "--no-rrd",
            "-q",
        ]
    )
    assert rc in (0, 3)
    ev = pl.read_csv(out / "events.csv")
    assert len(ev) == len(plain) and ev["localized"].all()


def _xacro_package(tmp: Path) -> Path:
    """The bundled UR5 as a xacro package: a macro file included through $(find), meshes as
    package://, an argument and an expression."""
    pkg = tmp / "ws" / "src" / "ur5_ftlog"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes" / "collision").mkdir(parents=True)
    (pkg / "package.xml").write_text(
        '<?xml version="1.0"?><package format="3"><name>ur5_ftlog</name><version>0.0.0'
        "</version><description>t</description><maintainer email='a@b.c'>a</maintainer>"
        "<license>BSD</license></package>"
    )
    text = bundled_urdf("ur5_ft.urdf")
    body = text[text.index(">", text.index("<robot")) + 1 : text.rindex("</robot>")]
    body = body.replace(
        "package://example-robot-data/robots/ur_description/meshes/ur5/",
        "package://ur5_ftlog/meshes/",
    )
    # one mass written as an expression of an argument
    body = body.replace('<mass value="2.275"/>', '<mass value="${2.0 * scale + 0.275}"/>', 1)
    (pkg / "urdf" / "body.xacro").write_text(
        '<?xml version="1.0"?><robot xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:macro name="ur5_body" params="scale">' + body + "</xacro:macro></robot>"
    )
    (pkg / "urdf" / "ur5.urdf.xacro").write_text(
        '<?xml version="1.0"?><robot name="ur5" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:arg name="scale" default="7"/>'
        '<xacro:include filename="$(find ur5_ftlog)/urdf/body.xacro"/>'
        '<xacro:ur5_body scale="$(arg scale)"/></robot>'
    )
    (pkg / "meshes" / "collision" / "base.stl").write_bytes(b"solid x\nendsolid x\n")
    return pkg


def test_xacro_description_with_package_meshes(
    sessions: Path, plain: pl.DataFrame, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pkg = _xacro_package(tmp_path)
    assert '<mass value="2.275"/>' in bundled_urdf("ur5_ft.urdf")
    out = tmp_path / "o"
    argv = [
        "analyze",
        str(_path(sessions, "plain")),
        "--urdf",
        str(pkg / "urdf" / "ur5.urdf.xacro"),
        "--xacro-arg",
        "scale:=1",
        "--package-path",
        str(tmp_path / "ws"),
        "--out",
        str(out),
        "--no-rrd",
        "-q",
    ]
    assert main(argv) == 0
    _same(pl.read_csv(out / "events.csv"), plain)
    err = capsys.readouterr().err
    assert "ftlog: note: 13 of 14 meshes the robot description names are not found" in err
    report = (out / "report.md").read_text()
    assert "ur5.urdf.xacro (xacro)" in report
    # the default argument (scale 7) gives another robot: the expression was evaluated
    argv[argv.index("--xacro-arg") : argv.index("--xacro-arg") + 2] = []
    out2 = tmp_path / "o2"
    argv[argv.index(str(out))] = str(out2)
    main(argv)
    ev = pl.read_csv(out2 / "events.csv")
    force = ev["peak_force_n"].to_numpy()
    assert len(ev) != len(plain) or not np.allclose(force, plain["peak_force_n"], atol=1e-3)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (
            '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa">]>'
            '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            '<link name="&a;"/></robot>',
            "a DOCTYPE or ENTITY declaration",
        ),
        (
            '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            '<link name="${10**10**10}"/></robot>',
            "xacro",
        ),
        (
            '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            '<link name="$(env HOME)"/></robot>',
            "$(env HOME) is not allowed",
        ),
        (
            '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            '<xacro:include filename="$(find nowhere_pkg)/x.xacro"/></robot>',
            "$(find nowhere_pkg): no such package",
        ),
        (
            '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            "<link name=\"${__import__('os').system('true')}\"/></robot>",
            "xacro failed",
        ),
    ],
)
def test_hostile_xacro_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, message: str
) -> None:
    from ftlog.dynamics import xacro_run

    x = tmp_path / "r.urdf.xacro"
    x.write_text(content)
    old = xacro_run.TIMEOUT_S
    xacro_run.TIMEOUT_S = 3.0
    try:
        rc = main(
            [
                "analyze",
                str(ROOT_FIX / "moving_6dof.mcap"),
                "--urdf",
                str(x),
                "--out",
                str(tmp_path),
            ]
        )
    finally:
        xacro_run.TIMEOUT_S = old
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    last = err[-1]
    assert last.startswith("ftlog: error: ") and message in last
    assert "Traceback" not in "\n".join(err)


ROOT_FIX = Path(__file__).parents[2] / "fixtures"


def test_tf_tree_with_a_cycle_is_one_line(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ftlog.dynamics.urdf import Pose
    from ftlog.io.tf import TfEdge, resolve

    # a cycle a -> b -> c -> a that never reaches the robot: the walk ends, no link found
    edges = [TfEdge(p, c, Pose(), True) for p, c in (("a", "b"), ("b", "c"), ("c", "a"))]
    assert resolve("a", {"ft_sensor", "base_link"}, edges) is None
    edges.append(TfEdge("ft_sensor", "c", Pose(), True))
    found = resolve("a", {"ft_sensor", "base_link"}, edges)
    assert found is not None and found[0] == "ft_sensor" and found[2] == 2
    # from the CLI: the tf-frame session with its TF tree cut off
    cut = tmp_path / "cut.mcap"
    _rewrite(_path(sessions, "tf-frame"), cut, drop="/tf_static")
    rc = main(["analyze", str(cut), "--out", str(tmp_path / "o"), "-q"])
    assert rc == 1
    assert (
        capsys.readouterr()
        .err.strip()
        .startswith(
            "ftlog: error: the wrench's frame 'ft_sensor_driver' is not a URDF link and no fixed "
            "/tf_static or /tf transform joins it to one (TF frames: none recorded;"
        )
    )


def _rewrite(src: Path, dst: Path, drop: str = "", shift_ns: int = 0) -> None:
    """``src`` rewritten by mcap's own writer: without topic ``drop``, every log time and
    header stamp moved by ``shift_ns`` (a header right after the CDR encapsulation)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as fi, open(dst, "wb") as fo:
        reader = make_reader(fi)
        w = Writer(fo)
        w.start()
        ids: dict[int, int] = {}
        for schema, channel, msg in reader.iter_messages():
            if channel.topic == drop:
                continue
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            data = bytearray(msg.data)
            if shift_ns:
                sec, nsec = struct.unpack_from("<iI", data, 4)
                t = sec * 10**9 + nsec + shift_ns
                struct.pack_into("<iI", data, 4, t // 10**9, t % 10**9)
            w.add_message(ids[channel.id], msg.log_time + shift_ns, bytes(data), msg.publish_time)
        w.finish()


def test_files_that_do_not_overlap_in_time_are_one_line(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = sessions / "split-files"
    late = tmp_path / "late_joints.mcap"
    _rewrite(folder / "joints.mcap", late, shift_ns=3600 * 10**9)
    rc = main(["analyze", str(folder / "wrench.mcap"), str(late), "--out", str(tmp_path), "-q"])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(
        r"ftlog: error: no wrench sample falls inside the joint states' time range \(wrench "
        r"\d+…\d+ ns, joints \d+…\d+ ns\): do the recordings overlap in time\?",
        err,
    ), err


def test_info_convert_identify_take_one_session_in_several_files(
    sessions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    folder = sessions / "split-files"
    assert main(["info", str(folder / "wrench.mcap"), str(folder / "joints.mcap"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    counts = {t["topic"]: t["count"] for t in info["topics"]}
    assert counts["/joint_states"] == round(DURATION * 500)
    assert counts["/ft_sensor/wrench"] == round(DURATION * 1000)
    assert main(["convert", str(folder), "--out", str(tmp_path / "f.parquet"), "-q"]) == 0
    table = pl.read_parquet(tmp_path / "f.parquet")
    assert len(table) == counts["/ft_sensor/wrench"] and table["valid"].mean() > 0.99
    rc = main(["identify", str(folder), "--out", str(tmp_path / "r.urdf"), "-q"])
    assert rc in (0, 3) and (tmp_path / "r.urdf").exists()


@pytest.mark.parametrize(
    "layout", ["tf-frame", "unstamped-wrench", "split-publishers", "empty-names", "slashed-frames"]
)
def test_layouts_in_a_ros1_bag(
    sessions: Path, plain: pl.DataFrame, tmp_path: Path, layout: str
) -> None:
    """The same layouts in a ROS 1 bag written by rosbags' own writer (ROS 1 encoding of
    TFMessage, Wrench and JointState, read through rosbags)."""
    from tests.formats import load, write_rosbag1

    bag = write_rosbag1(load(_path(sessions, layout)), tmp_path / f"{layout}.bag", "")
    extra = ("--sensor-frame", "ft_sensor") if layout == "unstamped-wrench" else ()
    out = tmp_path / "o"
    rc = main(["analyze", str(bag), "--out", str(out), "--no-rrd", "-q", *extra])
    assert rc in (0, 3)
    _same(pl.read_csv(out / "events.csv"), plain)


@pytest.mark.parametrize("layout", ["tf-frame", "split-publishers"])
def test_layouts_in_a_ros2_bag(
    sessions: Path, plain: pl.DataFrame, tmp_path: Path, layout: str
) -> None:
    """The same in a ROS 2 bag folder (sqlite3) written by rosbags' own writer."""
    from tests.formats import load, write_rosbag2

    bag = write_rosbag2(load(_path(sessions, layout)), tmp_path / layout, "sqlite3")
    out = tmp_path / "o"
    assert main(["analyze", str(bag), "--out", str(out), "--no-rrd", "-q"]) in (0, 3)
    _same(pl.read_csv(out / "events.csv"), plain)


def _stream(names: list[str]) -> JointStream:
    m = len(names)
    return JointStream(
        "/joint_states", np.arange(3), list(names), np.zeros((3, m)), np.zeros((3, m))
    )


def test_joint_names_under_a_prefix_are_mapped() -> None:
    """A driver's tf_prefix on the recording's names, or on the URDF's: one prefix is found
    alone; two arms on one topic need --joint-prefix, which the error says; a held joint is
    not looked for."""
    urdf = ["shoulder_joint", "elbow_joint", "finger_joint"]
    js = _stream(["robot1_shoulder_joint", "robot1_elbow_joint", "robot1_finger_joint"])
    note = js.map_prefixed(urdf)
    assert js.names == urdf
    assert note == (
        "/joint_states: 3 joints are recorded under other names (robot1_shoulder_joint for "
        "shoulder_joint, …); mapped onto the URDF's"
    )
    js = _stream(["shoulder_joint", "elbow_joint"])
    assert js.map_prefixed(["ur_shoulder_joint", "ur_elbow_joint"]) is not None
    assert js.names == ["ur_shoulder_joint", "ur_elbow_joint"]
    two = ["left_shoulder_joint", "left_elbow_joint", "right_shoulder_joint", "right_elbow_joint"]
    with pytest.raises(ModelError) as exc:
        _stream(two).map_prefixed(urdf[:2])
    assert str(exc.value) == (
        "/joint_states: the URDF's joints are recorded under several prefixes ('left_', "
        "'right_'); choose one with --joint-prefix PREFIX"
    )
    js = _stream(two)
    js.map_prefixed(urdf[:2], "right_")
    assert js.names == ["left_shoulder_joint", "left_elbow_joint", *urdf[:2]]
    js = _stream(["robot1_shoulder_joint", "robot1_elbow_joint"])  # the finger held
    js.map_prefixed(urdf[:2])
    assert js.names == urdf[:2]
    js = _stream(["robot1_shoulder_joint"])  # one of two: the usual error names the other
    assert js.map_prefixed(urdf[:2]) is None
