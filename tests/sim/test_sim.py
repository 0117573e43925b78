"""The simulator's physics (Pinocchio with an external force) against the analysis'
conventions: reading = predicted + (F, P × F)."""

from __future__ import annotations

import numpy as np
import pytest

from ftlog.dynamics.model import build_model
from ftlog.dynamics.rnea import link_poses, sensor_wrench
from ftlog.dynamics.urdf import parse_urdf
from ftlog.sim.motion import ContactSpec, SineTrajectory
from ftlog.sim.scenarios import UR5_JOINTS, bundled_urdf

pytest.importorskip("pinocchio")
from ftlog.sim.session import Physics, SessionSpec


def test_contact_wrench_convention() -> None:
    text = bundled_urdf("ur5_ft.urdf")
    rng = np.random.default_rng(0)
    traj = SineTrajectory(
        np.zeros(6),
        rng.uniform(0.2, 0.5, (6, 1)),
        rng.uniform(0.1, 0.3, (6, 1)),
        rng.uniform(0, 6, (6, 1)),
        10.0,
    )
    spec = SessionSpec("t", text, "ft_sensor", traj)
    phys = Physics(spec, rng)
    t = np.linspace(3.0, 3.3, 40)
    q, dq, ddq = traj.state(t)
    p_link = np.array([0.03, -0.05, 0.2])
    c = ContactSpec(
        "forearm_link",
        p_link,
        3.0,
        0.3,
        80.0,
        np.array([0.0, 0.6, 0.8]),
        np.array([1.0, 0.0, 0.0]),
        0.3,
    )
    f = c.force(t)
    reading = phys.wrench(UR5_JOINTS, q, dq, ddq, [("forearm_link", p_link, f)])
    model = build_model(parse_urdf(text), "ft_sensor")
    pred = sensor_wrench(model, q, dq, ddq)
    r, tr = link_poses(model, q, ["forearm_link"])["forearm_link"]
    p = np.einsum("kij,j->ki", r, p_link) + tr
    ext = np.concatenate((f, np.cross(p, f)), axis=1)
    np.testing.assert_allclose(reading - pred, ext, atol=1e-9)


def test_trajectory_derivatives_are_consistent() -> None:
    rng = np.random.default_rng(1)
    traj = SineTrajectory(
        np.zeros(3),
        rng.uniform(0.2, 0.5, (3, 2)),
        rng.uniform(0.1, 0.3, (3, 2)),
        rng.uniform(0, 6, (3, 2)),
        10.0,
    )
    t = np.linspace(0.0, 10.0, 200001)
    q, dq, ddq = traj.state(t)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, h, axis=0)[1:-1], dq[1:-1], atol=1e-6)
    # the quintic envelope has a jerk step at its knots: a central difference there is off by
    # about jerk·h
    np.testing.assert_allclose(np.gradient(dq, h, axis=0)[1:-1], ddq[1:-1], atol=1e-3)
    assert np.allclose(dq[t < 1.5], 0) and np.allclose(dq[t > 8.5], 0)


def test_simulate_cli_options(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from mcap.reader import make_reader

    from ftlog.cli.main import main

    out = tmp_path / "s.mcap"
    assert (
        main(
            [
                "simulate",
                "moving-6dof",
                "--out",
                str(out),
                "--duration",
                "8",
                "--force-sigma",
                "0.5",
                "--wrench-hz",
                "500",
                "--drift-scale",
                "0",
                "--mass-error",
                "0.03",
            ]
        )
        == 0
    )
    with open(out, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
        fh.seek(0)
        n = sum(
            1 for _, ch, _ in make_reader(fh).iter_messages() if ch.topic == "/ft_sensor/wrench"
        )
    truth = json.loads(meta["ftlog.ground_truth"]["json"])
    assert truth["noise"]["force_sigma_n"] == 0.5
    assert truth["noise"]["drift_per_s"] == [0.0] * 6
    assert truth["mass_error"] == 0.03
    assert n == 4000 and len(truth["contacts"]) == 1
