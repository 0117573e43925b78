"""Identification: the regressor against Pinocchio, base parameters, physical consistency, the
URDF writer, and recovery of a Pinocchio-simulated robot with known parameters."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from ftlog.cli.main import main
from ftlog.dynamics.consistency import (
    _params_and_jac,
    _to_theta,
    from_pseudo,
    is_consistent,
    nearest_consistent,
    pseudo_inertia,
)
from ftlog.dynamics.model import G0, build_model
from ftlog.dynamics.parameter_fit import base_structure
from ftlog.dynamics.regressor import (
    N_PARAMS,
    model_params,
    params_to_inertial,
    regressor,
    with_params,
)
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.dynamics.urdf import load_urdf, parse_urdf
from ftlog.engine.stages import analyze
from ftlog.export.urdf import identified_urdf
from ftlog.identification import IdentifySettings, identify_sessions
from ftlog.io.session import read_session
from ftlog.metrics.score import load_truth
from ftlog.options import AnalyzeOptions
from ftlog.sim.scenarios import bundled_urdf
from tests.conftest import DATA, ROOT, random_states, with_base_sensor

CALIB = ROOT / "fixtures" / "calib_6dof_err.mcap"
MOVING_ERR = ROOT / "fixtures" / "moving_6dof_err.mcap"
CASES = {"ur5": (DATA / "ur5_robot.urdf", "world"), "panda": (DATA / "panda.urdf", "panda_link0")}


def _pin_state(pin, pm, model, q, dq, ddq):  # type: ignore[no-untyped-def]
    """Pinocchio's (q, v, a) of one frame of our joint-ordered state."""
    qq, vv, aa = pin.neutral(pm), np.zeros(pm.nv), np.zeros(pm.nv)
    for i, jn in enumerate(model.joint_names):
        jt = pm.joints[pm.getJointId(jn)]
        qq[jt.idx_q], vv[jt.idx_v], aa[jt.idx_v] = q[i], dq[i], ddq[i]
    return qq, vv, aa


def _model(name: str):  # type: ignore[no-untyped-def]
    path, root = CASES[name]
    text = with_base_sensor(path.read_text(), root)
    return text, build_model(parse_urdf(text), "ft_sensor")


@pytest.mark.parametrize("name", sorted(CASES))
def test_regressor_matches_pinocchio(name: str) -> None:
    pin = pytest.importorskip("pinocchio")
    text, model = _model(name)
    q, dq, ddq = random_states(model, 40, np.random.default_rng(5))
    ours = regressor(model, q, dq, ddq, block=7)  # odd block: block edges
    pm = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    pm.gravity.linear = np.array([0.0, 0.0, -G0])
    data = pm.createData()
    for k in range(len(q)):
        qq, vv, aa = _pin_state(pin, pm, model, q[k], dq[k], ddq[k])
        ref = pin.computeJointTorqueRegressor(pm, data, qq, vv, aa)[:6]
        for b, st in enumerate(model.steps, start=1):
            jid = pm.getJointId(st.joint)
            # the reading is minus the wrench the free-flyer root must apply
            got = ours[k, :, N_PARAMS * b : N_PARAMS * (b + 1)]
            want = -ref[:, N_PARAMS * (jid - 1) : N_PARAMS * jid]
            assert np.allclose(got, want, atol=1e-10 * max(1.0, np.abs(want).max()))


@pytest.mark.parametrize("urdf", ["ur5_ft.urdf", "ur5_wrist_probe.urdf"])
def test_regressor_times_parameters_is_the_batch_rnea(urdf: str) -> None:
    sensor = "ft_sensor" if urdf == "ur5_ft.urdf" else "ft_wrist"
    model = build_model(parse_urdf(bundled_urdf(urdf)), sensor)
    q, dq, ddq = random_states(model, 300, np.random.default_rng(2))
    y = regressor(model, q, dq, ddq)
    assert y.shape == (300, 6, N_PARAMS * len(model.bodies))
    assert np.allclose(y @ model_params(model), sensor_wrench(model, q, dq, ddq), atol=1e-10)
    # one frame at a time equals the batch
    assert np.allclose(regressor(model, q[[17]], dq[[17]], ddq[[17]])[0], y[17])


def test_base_parameters_match_pinocchio_rank_and_regroup_exactly() -> None:
    pin = pytest.importorskip("pinocchio")
    text, model = _model("ur5")
    s = base_structure(model)
    # rank of Pinocchio's base-wrench regressor (moving bodies) with the six bias columns
    pm = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    data = pm.createData()
    q, dq, ddq = random_states(model, 30, np.random.default_rng(9))
    rows = []
    for k in range(len(q)):
        qq, vv, aa = _pin_state(pin, pm, model, q[k], dq[k], ddq[k])
        r = pin.computeJointTorqueRegressor(pm, data, qq, vv, aa)[:6]
        rows.append(np.hstack((np.eye(6), r[:, N_PARAMS:])))
    a = np.vstack(rows)
    rank = np.linalg.matrix_rank(a / np.maximum(np.linalg.norm(a, axis=0), 1e-12), tol=1e-8)
    assert len(s.columns) + 6 == rank
    # the regrouping is exact: Y pi = Y_base (T pi) + bias part, for any parameters
    pi = model_params(model) * np.random.default_rng(1).uniform(
        0.5, 1.5, N_PARAMS * len(model.bodies)
    )
    y = regressor(model, q, dq, ddq)
    assert np.allclose(y @ pi, y[:, :, s.columns] @ (s.t_map @ pi) + s.bias_map @ pi, atol=1e-9)


def test_pseudo_inertia_round_trip_and_jacobian() -> None:
    p = np.array([2.0, 0.1, 0.2, -0.1, 0.3, 0.01, 0.25, 0.02, 0.0, 0.2])
    assert np.allclose(from_pseudo(pseudo_inertia(p)), p)
    assert np.allclose(_params_and_jac(_to_theta(p, 1e-9)[None])[0][0], p)
    th = np.random.default_rng(0).normal(size=(3, 10))
    pi, jac = _params_and_jac(th)
    for k in range(10):
        d = th.copy()
        d[:, k] += 1e-7
        assert np.allclose((_params_and_jac(d)[0] - pi) / 1e-7, jac[:, :, k], atol=1e-4)


def test_consistency_is_the_physical_one() -> None:
    m, c = 1.5, np.array([0.01, -0.02, 0.1])
    good = np.diag([0.02, 0.03, 0.04])
    from ftlog.dynamics.regressor import inertial_params

    assert is_consistent(inertial_params(m, c, good))
    # the triangle inequality broken (Ixx > Iyy + Izz), inertia still positive definite
    assert not is_consistent(inertial_params(m, c, np.diag([0.08, 0.03, 0.04])))
    assert not is_consistent(inertial_params(-m, c, good))


def test_nearest_consistent_projects_and_keeps_what_is_consistent() -> None:
    from ftlog.dynamics.regressor import inertial_params

    bad = inertial_params(1.0, np.zeros(3), np.diag([0.08, 0.03, 0.04]))
    good = inertial_params(1.0, np.array([0.0, 0.0, 0.05]), np.diag([0.02, 0.03, 0.04]))
    eye = np.eye(10)
    got_bad = nearest_consistent(eye, bad, 100 * eye, good, np.ones(10))
    assert is_consistent(got_bad)
    got_good = nearest_consistent(eye, good * 1.05, 1e4 * eye, good, np.ones(10))
    assert np.allclose(got_good, good * 1.05, rtol=1e-4, atol=1e-7)


def _true_params(model, truth):  # type: ignore[no-untyped-def]
    pt = model_params(model).copy()
    for k, st in enumerate(model.steps, start=1):
        pt[N_PARAMS * k : N_PARAMS * (k + 1)] = truth["robot_params"][st.joint]
    return pt


@pytest.fixture(scope="module")
def calib():  # type: ignore[no-untyped-def]
    ident, warnings = identify_sessions([CALIB], AnalyzeOptions())
    return ident, warnings


def test_identification_recovers_the_simulated_robot_within_its_uncertainty(calib) -> None:  # type: ignore[no-untyped-def]
    ident, warnings = calib
    truth = load_truth(read_session(CALIB).metadata)
    assert truth is not None and truth["mass_error"] > 0
    beta_true = ident.structure.t_map @ _true_params(ident.nominal, truth)
    f = ident.fit
    z = (f.beta - beta_true) / f.beta_sigma
    assert f.excited.all()
    assert np.abs(z).max() < 4.0, ident.structure.names[int(np.argmax(np.abs(z)))]
    assert 0.5 < np.sqrt(np.mean(z**2)) < 1.6  # the stated uncertainty is neither low nor high
    # the consistent parameters reproduce the base parameters within their uncertainty
    assert np.all(np.abs(ident.beta_consistent - f.beta) < 0.5 * f.beta_sigma + 1e-9)
    for b in ident.fitted_bodies:
        assert is_consistent(ident.pi[N_PARAMS * b : N_PARAMS * (b + 1)])
    # the noise per channel is the simulator's (0.2 N, 0.01 N·m)
    assert np.allclose(f.sigma[:3], 0.2, rtol=0.05) and np.allclose(f.sigma[3:], 0.01, rtol=0.15)
    # drift per second as simulated (the bias itself carries regrouped constant weight)
    assert np.allclose(ident.sessions[0].drift, truth["noise"]["drift_per_s"], atol=2e-4)
    assert not warnings and not ident.warnings


def _strip_inertials(text: str) -> str:
    return re.sub(r"<inertial>.*?</inertial>", "<inertial/>", text, flags=re.S)


@pytest.mark.long
def test_identify_cli_writes_a_urdf_that_changes_only_inertials(tmp_path: Path) -> None:
    out = tmp_path / "robot_identified.urdf"
    assert main(["identify", str(CALIB), "--out", str(out), "-q"]) == 0
    for name in ("robot_identified.urdf", "robot_identified.params.csv", "robot_identified.md"):
        assert (tmp_path / name).stat().st_size > 0
    nominal = bundled_urdf("ur5_ft.urdf")
    written = out.read_text()
    assert _strip_inertials(written) == _strip_inertials(nominal)  # byte for byte elsewhere
    assert written != nominal
    # the file holds the consistent parameters the identification found
    ident, _ = identify_sessions([CALIB], AnalyzeOptions())
    again = model_params(build_model(load_urdf(out), "ft_sensor"))
    for b in ident.fitted_bodies:
        sl = slice(N_PARAMS * b, N_PARAMS * (b + 1))
        assert np.allclose(again[sl], ident.pi[sl], rtol=1e-6, atol=1e-8)
    import polars as pl

    params = pl.read_csv(tmp_path / "robot_identified.params.csv")
    assert params.columns == [
        "kind", "name", "session", "nominal", "identified", "consistent", "sigma",
        "prior_sigma", "excited",
    ]  # fmt: skip
    assert params.filter(pl.col("kind") == "base").height == len(ident.fit.beta)
    assert params.filter(pl.col("kind") == "drift_per_s").height == 6


@pytest.mark.long
def test_calibrate_on_one_session_analyze_another(tmp_path: Path) -> None:
    """The issue's target: residual RMS at least 4× lower than with the nominal URDF, at most
    0.1 N·m; contacts on the model-error session localized within 5 mm."""
    out = tmp_path / "cal.urdf"
    assert main(["identify", str(CALIB), "--out", str(out), "-q"]) == 0
    nominal = analyze(MOVING_ERR, AnalyzeOptions(identify=False))
    calibrated = analyze(MOVING_ERR, AnalyzeOptions(urdf=out, identify=False))
    r0, r1 = (
        nominal.compensation.residual.moment_rms_nm,
        calibrated.compensation.residual.moment_rms_nm,
    )
    assert r0 / r1 >= 4.0 and r1 <= 0.1, (r0, r1)
    assert nominal.scores.score is not None and calibrated.scores.score is not None
    assert calibrated.scores.score.n_found == 9 and not calibrated.scores.score.false_events
    assert calibrated.scores.score.medians()["pos_err_m"] <= 0.005
    # the model error does matter: fewer contacts localized, and less well
    n_nominal = sum(e.loc.localized for e in nominal.localization.events)
    assert n_nominal < 9
    assert (
        nominal.scores.score.medians()["pos_err_m"]
        > 2 * calibrated.scores.score.medians()["pos_err_m"]
    )


def test_analyze_identify_on_the_session_itself(tmp_path: Path) -> None:
    assert main(["analyze", str(MOVING_ERR), "--identify", "--out", str(tmp_path), "-q",
                 "--no-rrd"]) == 0  # fmt: skip
    assert (tmp_path / "robot_identified.urdf").exists()
    assert "## Identification" in (tmp_path / "report.md").read_text()


@pytest.mark.long
def test_the_default_identifies_when_the_model_leaves_a_residual(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """#15: default options identify the robot on a session whose URDF's model leaves more
    than the sensor's noise (3 %/3 mm of model error), and say so; --no-identify keeps the
    URDF's; a session the nominal model explains is not identified."""
    a = analyze(MOVING_ERR)
    assert a.robot.identification is not None and a.robot.note is not None
    assert a.robot.note.startswith("the URDF's model left a collision-free residual")
    assert a.compensation.residual.moment_rms_nm < 0.03
    assert a.scores.score is not None and a.scores.score.medians()["pos_err_m"] <= 0.003
    assert analyze(MOVING_ERR, AnalyzeOptions(identify=False)).robot.identification is None
    exact = analyze(Path(__file__).parents[2] / "fixtures" / "moving_6dof.mcap")
    assert exact.robot.identification is None and exact.robot.note is None
    capsys.readouterr()
    rc = main(["analyze", str(MOVING_ERR), "--out", str(tmp_path / "d"), "-q", "--no-rrd"])
    assert rc == 0  # the identification's notes (#34: about ftlog's own choice) exit 0
    assert "ftlog: warning" not in capsys.readouterr().err
    assert "## The robot's model" in (tmp_path / "d" / "report.md").read_text()
    a = analyze(MOVING_ERR, AnalyzeOptions(identify=True))
    assert a.robot.identification is not None
    assert a.robot.identification.sessions[0].n_events == 9  # the contacts were left out
    assert a.scores.score is not None and a.scores.score.medians()["pos_err_m"] <= 0.005
    assert a.compensation.residual.moment_rms_nm <= 0.1


def test_identify_several_sessions_one_bias_each() -> None:
    ident, _ = identify_sessions(
        [CALIB, MOVING_ERR], AnalyzeOptions(), IdentifySettings(max_frames=20_000)
    )
    assert [s.name for s in ident.sessions] == ["calib_6dof_err", "moving_6dof_err"]
    assert ident.fit.bias.shape == (2, 6)
    assert ident.sessions[1].n_events == 9 and ident.sessions[0].n_events == 0
    assert max(s.rms_identified[1] for s in ident.sessions) < 0.05


def test_identify_usage_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["identify", str(CALIB), "--out", str(tmp_path / "r.txt")])
    assert e.value.code == 2
    assert "ftlog: error: argument --out: give the identified model a .urdf name" in (
        capsys.readouterr().err
    )
    wrist = ROOT / "fixtures" / "wrist_probe.mcap"
    assert main(["identify", str(CALIB), str(wrist), "--out", str(tmp_path / "r.urdf"), "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"ftlog: error: {wrist}: another robot or sensor (ft_wrist")
    assert not (tmp_path / "r.urdf").exists()


URDF_FIXED_CHILD = """<?xml version="1.0"?>
<robot name="two">
  <link name="s"/>
  <joint name="j" type="revolute"><parent link="s"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="a">
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>
  <joint name="f" type="fixed"><parent link="a"/><child link="b"/>
    <origin xyz="0.3 0 0" rpy="0 0 1.5707963"/></joint>
  <link name="b"><inertial><origin xyz="0.05 0 0"/><mass value="2.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>
"""


def test_urdf_writer_keeps_fixed_links_and_inserts_missing_inertials() -> None:
    model = build_model(parse_urdf(URDF_FIXED_CHILD), "s")
    pi = model_params(model)
    body = slice(N_PARAMS, 2 * N_PARAMS)
    _, c0, i0 = params_to_inertial(pi[body])
    from ftlog.dynamics.regressor import inertial_params

    # a heavier body: the difference goes to link a (which had no inertial), b keeps its own
    heavier = pi.copy()
    heavier[body] = pi[body] + inertial_params(0.5, np.array([0.1, 0.0, 0.0]), 1e-3 * np.eye(3))
    text, notes = identified_urdf(model, heavier, [1])
    assert not notes and '<mass value="2.0"/>' in text
    again = build_model(parse_urdf(text), "s")
    assert np.allclose(model_params(again)[body], heavier[body], atol=1e-8)
    # a lighter body than b alone: all of it goes to a, b's inertial is removed, with a note
    lighter = pi.copy()
    lighter[body] = inertial_params(1.0, c0, 0.5 * i0)
    text, notes = identified_urdf(model, lighter, [1])
    assert len(notes) == 1 and "inertials of b are removed" in notes[0]
    again = build_model(parse_urdf(text), "s")
    assert again.urdf.links["b"].inertial is None
    assert np.allclose(model_params(again)[body], lighter[body], atol=1e-8)


def test_with_params_round_trip() -> None:
    model = build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    pi = model_params(model)
    assert np.allclose(model_params(with_params(model, pi)), pi, atol=1e-12)


def test_a_session_that_barely_moves_warns_and_keeps_the_nominal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Experiment 1 of the paper holds the arm still: nothing dynamic is excited."""
    exp1 = ROOT / "fixtures" / "paper_exp1.mcap"
    out = tmp_path / "r.urdf"
    assert main(["identify", str(exp1), "--out", str(out), "-q"]) == 3
    err = capsys.readouterr().err
    assert "ftlog: warning: the motion excites the parameters poorly (condition number" in err
    assert "base parameters not excited by the data (kept near nominal)" in err
    ident, _ = identify_sessions([exp1], AnalyzeOptions())
    assert not ident.fit.excited.any()
    # what the data cannot tell stays at the nominal values
    assert np.allclose(ident.pi, ident.pi_nominal, rtol=0.02, atol=1e-4)
