"""The analysis adapts to the session (#13): a matrix of simulated sessions (Pinocchio
physics) at other rates, without velocities, with joint noise, an unmodelled tool, a clock
offset between the streams, light oscillating pushes and drift through continuous motion,
each analyzed from the CLI: no internal error, every contact one event."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.sim.scenarios import run_scenario
from ftlog.sim.session import SensorNoise

DATA = Path(__file__).parents[1] / "data"
NOISE_FLOOR_F = 0.2 * 3**0.5  # RMS |F| of the simulated sensor's white noise, N
NOISE_FLOOR_M = 0.01 * 3**0.5  # N·m


def _analyze(
    tmp: Path, name: str, scenario: str, *args: str, **sim: Any
) -> tuple[int, pl.DataFrame, pl.DataFrame | None, str, str]:
    session = tmp / f"{name}.mcap"
    run_scenario(scenario, session, **sim)
    return _analyze_session(session, tmp / name, *args)


def _analyze_session(
    session: Path, out: Path, *args: str
) -> tuple[int, pl.DataFrame, pl.DataFrame | None, str, str]:
    rc = main(["analyze", str(session), "--out", str(out), "--no-rrd", "-q", *args])
    events = pl.read_csv(out / "events.csv")
    errs = out / "errors.csv"
    report = (out / "report.md").read_text()
    return rc, events, pl.read_csv(errs) if errs.exists() else None, report, str(out)


def _residual(report: str) -> tuple[float, float]:
    m = re.search(r"RMS \|F\| ([0-9.]+) N, RMS \|M\| ([0-9.]+) N·m", report)
    assert m is not None
    return float(m[1]), float(m[2])


def _every_contact_once(events: pl.DataFrame, errors: pl.DataFrame | None) -> None:
    assert errors is not None
    assert errors["detected"].all(), errors
    assert len(events) == len(errors), "a contact split in several events, or a false one"


MATRIX = [
    ("w100_j79_novel", {"wrench_hz": 100.0, "joint_hz": 79.0, "joint_velocities": False}),
    ("w125", {"wrench_hz": 125.0, "joint_hz": 125.0, "joint_velocities": False}),
    ("w50_j20", {"wrench_hz": 50.0, "joint_hz": 20.0, "joint_velocities": False}),
    ("w10k_j1k", {"wrench_hz": 10_000.0, "joint_hz": 1000.0, "duration_s": 7.0}),
    ("j_faster", {"wrench_hz": 200.0, "joint_hz": 1000.0}),
    ("jnoise", {"joint_noise_rad": 2e-5}),
    ("bits16", {"noise": SensorNoise(encoder_bits=16)}),
    # a driver publishing at 79 Hz the latest update of a 40 Hz controller (repeats), and
    # at 250 Hz a 125 Hz one's, with message velocities (republished alike)
    (
        "j79_over_40",
        {"wrench_hz": 100.0, "joint_hz": 79.0, "joint_update_hz": 40.0, "joint_velocities": False},
    ),
    ("j250_over_125", {"joint_hz": 250.0, "joint_update_hz": 125.0}),
    # point-to-point moves with trapezoidal velocity profiles: the acceleration steps at
    # every start, cruise and stop (with joint noise; and at 125 Hz, positions only)
    ("ptp_jnoise", {"motion": "ptp", "joint_noise_rad": 2e-5}),
    (
        "ptp_w125",
        {"motion": "ptp", "wrench_hz": 125.0, "joint_hz": 125.0, "joint_velocities": False},
    ),
    # joint states stamped on arrival (exponential delays, mean 0.5 ms)
    (
        "j79_arrival",
        {
            "wrench_hz": 100.0,
            "joint_hz": 79.0,
            "joint_stamp_delay_s": 5e-4,
            "joint_velocities": False,
        },
    ),
]


#: the matrix's cases that take longest: long end-to-end runs, CI's (-m long)
_LONG_MATRIX = ("ptp_jnoise", "ptp_w125", "bits16", "w50_j20")


@pytest.mark.parametrize(
    ("name", "sim"),
    [pytest.param(*m, marks=pytest.mark.long) if m[0] in _LONG_MATRIX else m for m in MATRIX],
    ids=[m[0] for m in MATRIX],
)
def test_matrix_every_contact_is_one_event(tmp_path: Path, name: str, sim: dict[str, Any]) -> None:
    """Contacts on the UR5's collision meshes, analyzed with them (as a robot's description
    comes): every contact one event, and at 100 Hz and up localized within its r95."""
    sim = {"seed": 11, "duration_s": 13.0, "package_paths": [DATA], **sim}
    rc, events, errors, _, _ = _analyze(
        tmp_path, name, "moving-6dof", "--package-path", str(DATA), **sim
    )
    assert rc in (0, 3)
    _every_contact_once(events, errors)
    assert errors is not None
    if sim.get("wrench_hz", 1000.0) >= 100:
        assert events["localized"].sum() >= len(events) - 1
        assert errors["pos_err_m"].median() <= 0.006
        both = errors.join(events, on="event_id").filter(pl.col("localized"))
        assert (both["pos_err_m"] <= 3 * both["r95_m"]).all()


OTHER_ROBOTS = [
    # a 7-DOF arm with two finger joints on a base sensor, 100 Hz / 79 Hz without velocities
    ("panda_base_100hz", {"wrench_hz": 100.0, "joint_hz": 79.0, "joint_velocities": False}),
    # the same arm with the sensor at its flange (contacts on the hand and fingers), stamped
    # on arrival
    ("panda_flange", {"sensor_link": "panda_link8", "joint_stamp_delay_s": 3e-4}),
    # example-robot-data's UR5 (no sensor link: its root carries the robot) at 125 Hz
    ("ur5_erd_125hz", {"wrench_hz": 125.0, "joint_hz": 125.0, "joint_velocities": False}),
    # Kinova's Gen3 (ros_kortex): four continuous joints, two of them reported modulo a turn
    ("gen3_wrapped", {"wrench_hz": 500.0, "joint_hz": 100.0, "layout": "wrapped-continuous"}),
]


@pytest.mark.parametrize(("name", "sim"), OTHER_ROBOTS, ids=[m[0] for m in OTHER_ROBOTS])
def test_robots_we_did_not_model_ourselves(tmp_path: Path, name: str, sim: dict[str, Any]) -> None:
    """Descriptions from example-robot-data and ros_kortex (``tests/data``) simulated by
    Pinocchio and analyzed as they are: every contact one event, localized within
    millimetres."""
    robot = (
        DATA
        / {"ur5": "ur5_robot.urdf", "panda": "panda.urdf", "gen3": "kinova_gen3.urdf"}[
            name.split("_")[0]
        ]
    )
    sim = {"seed": 12, "duration_s": 16.0, "robot_urdf": robot, **sim}
    rc, events, errors, _, _ = _analyze(tmp_path, name, "any-robot", **sim)
    assert rc in (0, 3)
    _every_contact_once(events, errors)
    assert errors is not None
    assert events["localized"].sum() >= len(events) - 1
    assert errors["pos_err_m"].median() <= 0.005


def test_the_irb120_probe_rig_from_its_own_xacro(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """#13's real rig rebuilt: ROS-Industrial's IRB 120 (its xacro macro through $(find), its
    package:// collision meshes) with a wrist sensor carrying a 0.35 kg probe, wrench at 100
    Hz, joint states at 79 Hz without velocities from a driver republishing a 40 Hz
    controller; analyzed as a user would, from the xacro with a relative package path and
    the probe given no mass: every contact one event, localized, the probe weighed."""
    from ftlog.dynamics.xacro_run import expand

    abb = DATA / "abb"
    urdf = tmp_path / "irb120_probe.urdf"
    urdf.write_text(expand(abb / "irb120_probe.xacro", {}, [abb]))
    session = tmp_path / "rig.mcap"
    run_scenario(
        "any-robot",
        session,
        seed=5,
        duration_s=16.0,
        robot_urdf=urdf,
        sensor_link="ft_sensor",
        wrench_hz=100.0,
        joint_hz=79.0,
        joint_update_hz=40.0,
        joint_velocities=False,
    )
    monkeypatch.chdir(DATA)
    out = tmp_path / "out"
    argv = ["analyze", str(session), "--urdf", "abb/irb120_probe.xacro", "--xacro-arg"]
    argv += ["probe_mass:=0", "--package-path", "abb", "--out", str(out), "--no-rrd", "-q"]
    assert main(argv) in (0, 3)
    events = pl.read_csv(out / "events.csv")
    errors = pl.read_csv(out / "errors.csv")
    _every_contact_once(events, errors)
    assert events["localized"].all()
    assert errors["pos_err_m"].median() <= 0.005
    report = (out / "report.md").read_text()
    assert "republished by the driver, dropped" in report
    m = re.search(r"the tool's mass from the session: ([0-9.]+) ± ([0-9.]+) kg", report)
    assert m is not None and abs(float(m[1]) - 0.35) <= 0.05 * 0.35


def test_point_to_point_moves_warn_of_nothing(tmp_path: Path) -> None:
    """A UR5 moving point to point at 125 Hz (positions only): every contact one event, all
    but one at most localized, no warning. The last sample of a move into its rest pose
    had, with the old fingerprint weights (1, 1.2 … 2), the rest pose's fingerprint (3, 0,
    9, −1, −10 and 2 quanta apart): alone with it, it was dropped as a second publisher's,
    with a warning."""
    rc, events, errors, report, _ = _analyze(
        tmp_path,
        "ptp",
        "moving-6dof",
        seed=11,
        duration_s=13.0,
        motion="ptp",
        wrench_hz=125.0,
        joint_hz=125.0,
        joint_velocities=False,
    )
    assert rc == 0, report
    _every_contact_once(events, errors)
    assert events["localized"].sum() >= len(events) - 1
    assert "acceleration steps" in report


def test_joint_noise_on_a_moving_robot_stays_near_the_sensors_floor(tmp_path: Path) -> None:
    """The UR5's sines with 2e-5 rad of white joint noise, 30 s (its ramps' four kinks in
    them): the collision-free moment residual within 1.5× the sensor's noise (1.61× before
    kinks were fitted across on this seed; 1.11× now), every contact one event."""
    rc, events, errors, report, _ = _analyze(
        tmp_path, "jnoise30", "moving-6dof", seed=1, duration_s=30.0, joint_noise_rad=2e-5
    )
    assert rc == 0
    _every_contact_once(events, errors)
    f, m = _residual(report)
    assert m <= 1.5 * NOISE_FLOOR_M and f <= 1.1 * NOISE_FLOOR_F
    assert "kinks (the jerk steps where a smooth ramp starts or ends): 4 found" in report


def test_joint_noise_on_a_still_robot_adds_nothing(tmp_path: Path) -> None:
    rc, _, _, report, _ = _analyze(
        tmp_path,
        "still",
        "free-6dof",
        seed=3,
        duration_s=12.0,
        joint_noise_rad=2e-5,
        motion="still",
    )
    assert rc == 0
    f, m = _residual(report)
    assert m <= 1.5 * NOISE_FLOOR_M and f <= 1.1 * NOISE_FLOOR_F


def test_an_unmodelled_tool_is_weighed_from_the_session(tmp_path: Path) -> None:
    rc, events, errors, report, _ = _analyze(
        tmp_path,
        "tool",
        "wrist-probe",
        seed=4,
        duration_s=16.0,
        tool_mass=0.47,
        urdf_tool_mass=0.0,
    )
    assert rc == 0
    _every_contact_once(events, errors)
    m = re.search(
        r"the tool's mass from the session: ([0-9.]+) ± [0-9.e-]+ kg \(URDF 0 kg\), centre of "
        r"mass \(([-0-9.e]+), ([-0-9.e]+), ([-0-9.e]+)\) m",
        report,
    )
    assert m is not None, report
    assert abs(float(m[1]) - 0.47) <= 0.05 * 0.47
    # the probe's centre of mass: 20 mm past the sensor plus 75 mm along the rod
    com = [float(m[k]) for k in (2, 3, 4)]
    assert max(abs(com[0]), abs(com[1]), abs(com[2] - 0.095)) <= 0.005
    assert "(as `--payload 0.4" in report
    f, _ = _residual(report)
    assert f <= 1.2 * NOISE_FLOOR_F


OFFSETS_S = (0.008, 1.5, -0.4)


@pytest.fixture(scope="module")
def clocks(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One session (seed 12, 13 s) with the streams' clocks together, and with each of
    :data:`OFFSETS_S` between them; the first analyzed (``plain/``)."""
    root = tmp_path_factory.mktemp("clocks")
    for offset_s in (0.0, *OFFSETS_S):
        session = root / f"offset_{offset_s:g}.mcap"
        run_scenario("moving-6dof", session, seed=12, duration_s=13.0, clock_offset_s=offset_s)
    _analyze_session(root / "offset_0.mcap", root / "plain")
    return root


@pytest.mark.parametrize("offset_s", OFFSETS_S)
def test_a_clock_offset_is_found_and_corrected(
    clocks: Path, tmp_path: Path, offset_s: float
) -> None:
    """8 ms (two machines' clocks), and clocks a large part of a second or seconds apart
    (no common time), which the first-order estimate alone missed (1.5 s: 12.8 N·m left)."""
    err0 = pl.read_csv(clocks / "plain" / "errors.csv")
    rc, events, errors, report, _ = _analyze_session(
        clocks / f"offset_{offset_s:g}.mcap", tmp_path / "offset"
    )
    assert rc == 0
    m = re.search(r"clock offset \(joints ahead of the wrench\) ([-0-9.]+) ± ([0-9.]+) ms", report)
    assert m is not None and abs(float(m[1]) - offset_s * 1e3) <= 1.0 and "corrected" in report
    _every_contact_once(events, errors)
    assert errors is not None and err0 is not None
    assert errors["pos_err_m"].median() <= err0["pos_err_m"].median() + 0.0005
    # and no offset, none found
    assert "not significant, not corrected" in (clocks / "plain" / "report.md").read_text()


def test_given_time_offset(clocks: Path, tmp_path: Path) -> None:
    rc, _, errors, report, _ = _analyze_session(
        clocks / "offset_0.008.mcap", tmp_path / "given", "--time-offset", "0.008"
    )
    assert rc == 0 and "clock offset 8.000 ms given (--time-offset)" in report
    assert errors is not None and errors["detected"].all()


def test_a_light_oscillating_push_at_100_hz_is_one_localized_event(tmp_path: Path) -> None:
    rc, events, errors, _, _ = _analyze(
        tmp_path,
        "light",
        "light-push",
        seed=4,
        duration_s=20.0,
        wrench_hz=100.0,
        joint_hz=79.0,
        joint_velocities=False,
        noise=SensorNoise(force_sigma_n=0.05, moment_sigma_nm=0.003),
    )
    assert rc == 0
    _every_contact_once(events, errors)
    assert events["localized"].all()


@pytest.mark.parametrize(("seed", "duration_s"), [(22, 20.0), (40, 24.0), (41, 24.0), (44, 24.0)])
def test_light_pushes_in_the_default_sensor_noise_are_found(
    tmp_path: Path, seed: int, duration_s: float
) -> None:
    """The same pushes (1–2 N) in four times that noise (0.2 N an axis, unsmoothed at
    100 Hz): they fill 30–37 % of the session, which lifted the noise the levels come from
    above them (no event at all), and their swings about the levels split them. Each is
    one event now: the noise from stretches of time, the runs of one push kept together,
    and (the second session, where the pushes touch half the stretches) the noise measured
    again away from the pushes a first pass found. In the last two, pushes whose peaks
    stay under the on level (6 × the noise of single frames at 100 Hz) were missed; the
    sustained scale (the force averaged over 0.1 s, √10 less noise) finds them."""
    rc, events, errors, report, _ = _analyze(
        tmp_path,
        "light_noisy",
        "light-push",
        seed=seed,
        duration_s=duration_s,
        wrench_hz=100.0,
        joint_hz=79.0,
        joint_velocities=False,
    )
    assert rc in (0, 3)
    _every_contact_once(events, errors)
    f, _ = _residual(report)
    assert f <= 1.05 * NOISE_FLOOR_F


def test_drift_through_continuous_motion(tmp_path: Path) -> None:
    """A minute of motion after one rest window, the bias drifting 1.8 N/min (six times the
    issue's 0.3 N/min, so that a short session shows it)."""
    base = SensorNoise()
    noise = SensorNoise(drift_per_s=tuple(6 * 0.3 * d for d in base.drift_per_s))
    rc, events, errors, report, _ = _analyze(
        tmp_path, "drift", "moving-6dof", seed=13, duration_s=60.0, motion="continuous", noise=noise
    )
    assert rc == 0
    _every_contact_once(events, errors)
    assert events["localized"].all()
    f, _ = _residual(report)
    assert f <= 1.3 * NOISE_FLOOR_F
    m = re.search(r"drift ([0-9.]+) N/min", report)
    assert m is not None and abs(float(m[1]) - 1.8) <= 0.2


def test_a_push_that_never_turns_is_on_the_surface_or_flagged(tmp_path: Path) -> None:
    """A steady push (its direction never turns) has parallel lines of action that meet
    nowhere: on the probe (a collision cylinder) the point is where the line enters it; on
    the UR5's links (meshes only, not used) it is flagged, never a confident wrong point.
    The probe is modelled exactly (--shape-tolerance 0.001); taken as a stand-in (the
    default 1 cm) its points are flagged as uncertain along the line."""
    rc, events, errors, _, _ = _analyze(
        tmp_path,
        "probe",
        "wrist-probe",
        "--shape-tolerance",
        "0.001",
        seed=6,
        duration_s=13.0,
        motion="still",
        turn=False,
    )
    assert rc in (0, 3)
    _every_contact_once(events, errors)
    assert errors is not None and events["localized"].all()
    assert errors["pos_err_m"].max() <= 0.005
    assert events["on_surface"].all()
    _, events, errors, _, _ = _analyze(
        tmp_path, "ur5", "moving-6dof", seed=6, duration_s=13.0, motion="still", turn=False
    )
    assert errors is not None
    err = pl.col("pos_err_m").cast(pl.Float64)  # an all-empty column reads as text
    wrong = errors.filter(err.is_not_null() & (err > 0.02))
    assert wrong.is_empty(), wrong
    flagged = events.filter(~pl.col("localized"))["note"].to_list()
    assert all("never turns" in n or "near-parallel" in n or "surface" in n for n in flagged)


def test_a_steady_push_on_the_ur5_meshes(tmp_path: Path) -> None:
    """The UR5's collision meshes (tests/data, found through --package-path): steady pushes
    on a still robot, at points of the meshes an obstacle can reach, are localized where the
    line enters the surface, or flagged where it enters more than one place an obstacle
    could touch; without the meshes they are flagged."""
    data = Path(__file__).parents[1] / "data"
    sim = {"seed": 7, "duration_s": 13.0, "motion": "still", "turn": False}
    rc, events, errors, _, out = _analyze(
        tmp_path,
        "meshes",
        "moving-6dof",
        "--package-path",
        str(data),
        package_paths=[data],
        **sim,
    )
    assert rc in (0, 3)
    _every_contact_once(events, errors)
    assert errors is not None and events["localized"].any()
    both = errors.join(events, on="event_id").filter(pl.col("localized"))
    assert both["link_ok"].all() and both["pos_err_m"].max() <= 0.005
    flagged = events.filter(~pl.col("localized"))["note"].to_list()
    assert all(n.startswith("uncertain: r95") for n in flagged)
    session = tmp_path / "meshes.mcap"
    assert main(["analyze", str(session), "--out", str(tmp_path / "bare"), "--no-rrd", "-q"]) in (
        0,
        3,
    )
    bare = pl.read_csv(tmp_path / "bare" / "events.csv", infer_schema_length=0)
    assert (bare["localized"] == "false").all()
    del out


@pytest.mark.long
def test_a_coarse_encoder_gives_few_false_events(tmp_path: Path) -> None:
    """A 13-bit encoder (the joint crosses about one quantum a sample): every contact found,
    at most one false event (six before the filter knew the quantum's sawtooth)."""
    rc, events, errors, _, _ = _analyze(
        tmp_path,
        "bits13",
        "moving-6dof",
        seed=2,
        duration_s=20.0,
        noise=SensorNoise(encoder_bits=13),
    )
    assert rc in (0, 3)
    assert errors is not None and errors["detected"].all()
    assert len(events) - len(errors) <= 1
