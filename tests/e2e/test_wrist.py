"""Sensors anywhere on the robot (issue 8): a wrist sensor carrying a probe."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.dynamics.model import build_model
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.dynamics.sensor_link import better_links, likely_link
from ftlog.dynamics.urdf import parse_urdf
from tests import formats
from tests.conftest import ROOT

WRIST = ROOT / "fixtures" / "wrist_probe.mcap"
URDF = ROOT / "ftlog" / "data" / "ur5_wrist_probe.urdf"


def test_wrist_session_localizes_on_the_probe(tmp_path: Path) -> None:
    assert main(["analyze", str(WRIST), "--out", str(tmp_path), "-q", "--no-rrd"]) == 0
    err = pl.read_csv(tmp_path / "errors.csv")
    assert err["detected"].all() and err["link_ok"].all()
    assert err["pos_err_m"].median() <= 0.003
    assert len(pl.read_csv(tmp_path / "events.csv")) == len(err)


def test_a_probe_modelled_exactly_pins_its_contacts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """At 100 Hz (joints 79 Hz, no velocities, a massless tool in the URDF), one of five
    pushes on the probe turns too little (8°) to pin its depth along the line of action,
    and the probe's cylinder counts as a stand-in within 10 mm: it is uncertain, and the
    run says which option would pin it. Given, every contact is localized within 1 mm."""
    from ftlog.sim.scenarios import run_scenario

    session = tmp_path / "w.mcap"
    sim = {"wrench_hz": 100.0, "joint_hz": 79.0, "joint_velocities": False}
    run_scenario(
        "wrist-probe", session, seed=21, duration_s=20.0, tool_mass=0.4, urdf_tool_mass=0.0, **sim
    )
    args = ["analyze", str(session), "-q", "--no-rrd"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "--shape-tolerance 0.001 lets the surface pin the points" in err
    assert "1 contact on a link the URDF gives boxes, cylinders or spheres (probe (1))" in err
    assert main([*args, "--out", str(tmp_path / "b"), "--shape-tolerance", "0.001"]) == 0
    assert "--shape-tolerance 0.001" not in capsys.readouterr().err
    ev = pl.read_csv(tmp_path / "b" / "events.csv")
    errors = pl.read_csv(tmp_path / "b" / "errors.csv")
    assert ev["localized"].all() and len(ev) == 5
    assert errors["pos_err_m"].max() <= 0.001


def test_payload_stands_for_a_tool_without_inertial() -> None:
    text = URDF.read_text()
    bare = re.sub(r'(<link name="probe">)\s*<inertial>.*?</inertial>', r"\1", text, flags=re.S)
    full = build_model(parse_urdf(text), "ft_wrist")
    none = build_model(parse_urdf(bare), "ft_wrist")
    assert none.bodies[0].mass == 0
    point = build_model(parse_urdf(bare), "ft_wrist", payload=(0.35, 0.0, 0.0, 0.095))
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (50, 6))
    zero = np.zeros_like(q)
    # at rest, a point mass at the centre of mass loads the sensor exactly like the probe
    np.testing.assert_allclose(
        sensor_wrench(point, q, zero, zero), sensor_wrench(full, q, zero, zero), atol=1e-12
    )
    # moving, only the probe's own rotational inertia is missing: forces stay exact
    dq, ddq = rng.normal(0, 1, q.shape), rng.normal(0, 2, q.shape)
    np.testing.assert_allclose(
        sensor_wrench(point, q, dq, ddq)[:, :3], sensor_wrench(full, q, dq, ddq)[:, :3], atol=1e-12
    )


def test_payload_option_and_no_mass_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bare = tmp_path / "bare.urdf"
    bare.write_text(
        re.sub(
            r'(<link name="probe">)\s*<inertial>.*?</inertial>', r"\1", URDF.read_text(), flags=re.S
        )
    )
    # the tool's mass from the session itself (the probe is 0.35 kg, its centre 95 mm out)
    rc = main(
        ["analyze", str(WRIST), "--urdf", str(bare), "--out", str(tmp_path / "t"), "-q", "--no-rrd"]
    )
    assert rc == 0
    report = (tmp_path / "t" / "report.md").read_text()
    mass = float(re.search(r"the tool's mass from the session: ([0-9.]+) ±", report)[1])  # type: ignore[index]
    assert abs(mass - 0.35) <= 0.05 * 0.35
    assert "(as `--payload " in report
    err = pl.read_csv(tmp_path / "t" / "errors.csv")
    assert err["detected"].all() and err["pos_err_m"].median() <= 0.003
    # without the estimate, the warning
    rc = main(
        [
            "analyze",
            str(WRIST),
            "--urdf",
            str(bare),
            "--payload",
            "none",
            "--no-identify",
            "--out",
            str(tmp_path / "a"),
            "-q",
            "--no-rrd",
        ]
    )
    assert rc == 3
    assert (
        "ftlog: warning: the URDF gives no mass to anything the sensor ft_wrist carries; "
        "give the tool's with --payload MASS,CX,CY,CZ"
    ) in capsys.readouterr().err
    rc = main(
        [
            "analyze",
            str(WRIST),
            "--urdf",
            str(bare),
            "--payload",
            "0.35,0,0,0.095",
            "--out",
            str(tmp_path / "b"),
            "-q",
            "--no-rrd",
        ]
    )
    assert rc == 0
    err = pl.read_csv(tmp_path / "b" / "errors.csv")
    assert err["detected"].all() and err["pos_err_m"].median() <= 0.003


def test_ros1_bag_without_urdf_says_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    msgs = [
        m
        for m in formats.load(ROOT / "fixtures" / "moving_6dof.mcap", 1_765_000_002_000_000_000)
        if m[0] != "/robot_description"
    ]
    bag = formats.write_rosbag1(msgs, tmp_path / "s.bag", "")
    assert main(["analyze", str(bag), "--out", str(tmp_path / "o"), "-q"]) == 1
    assert capsys.readouterr().err.strip() == (
        "ftlog: error: no robot model: ROS 1 bags do not record /robot_description (it is a "
        "parameter, not a topic); give the URDF with --urdf"
    )


def test_the_sensors_link_is_read_off_its_readings() -> None:
    """Readings of a 0.35 kg probe's weight (and a bias, and noise) at the wrist: they fit a
    sensor at the links fixed to the probe (a sensor's name first), and not the base."""
    urdf = parse_urdf(URDF.read_text())
    model = build_model(urdf, "ft_wrist")
    rng = np.random.default_rng(4)
    q = rng.uniform(-2.0, 2.0, (400, model.n_joints))
    force = sensor_wrench(model, q, np.zeros_like(q), np.zeros_like(q))[:, :3]
    force += np.array([2.4, -1.7, 3.1]) + rng.normal(0.0, 0.2, force.shape)
    fits = better_links(urdf, "base_link", model.joint_names, q, force)
    assert [f.link for f in fits][:1] == ["ft_wrist"]
    assert {f.link for f in fits} <= {"ft_wrist", "tool0", "probe"}
    assert fits[0].mass_kg == pytest.approx(0.35, rel=0.05)
    assert fits[0].residual_n == pytest.approx(0.2 * 3**0.5, rel=0.15)
    assert better_links(urdf, "ft_wrist", model.joint_names, q, force) == []
    # a wrench that names no frame: the hint of its error
    hint = likely_link(urdf, model.joint_names, q, force)
    assert hint is not None and hint.startswith("its readings look like a sensor at `ft_wrist`")


def test_a_frame_id_naming_the_wrong_link_says_which(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The wrist session analyzed as if its sensor were at the base (a driver's default
    frame_id): the warning names the link the readings turn with."""
    argv = ["analyze", str(WRIST), "--sensor-frame", "base_link", "--out", str(tmp_path)]
    assert main([*argv, "-q", "--no-rrd"]) == 3
    err = capsys.readouterr().err
    assert re.search(
        r"ftlog: warning: the measured force is [0-9.]+× the robot's predicted load: check the "
        r"wrench's units and the URDF's masses; or the sensor is not at `base_link`: its "
        r"readings are the weight of 0\.3[0-9]+ kg turning with `ft_wrist` \(the URDF: 0\.35 "
        r"kg\)( or `[a-z0-9_]+` \(the URDF: 0\.35 kg\))*, within [0-9.]+ N "
        r"\(--sensor-frame ft_wrist\)\n",
        err,
    ), err
