"""A tool the URDF gives no mass, on a robot that never turns it (issue 35): the UR5's wrist
sensor carries a 0.4–1.2 kg probe modelled massless while the flange only translates
(trapezoidal moves and holds). Gravity alone cannot tell the tool's weight from the
sensor's bias there; its inertia m·(a − g) over the moves does. Simulated by Pinocchio,
analyzed from the CLI with default options: no event where only the velocity changes,
the fitted mass within 5 % and its centre within millimetres, in report.md."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.sim.scenarios import UR5_JOINTS, run_scenario, tool_translate
from ftlog.sim.session import Physics

NOISE_FLOOR_F = 0.2 * 3**0.5  # RMS |F| of the simulated sensor's white noise, N

RATES = [
    # the wrist-probe bags' rates: 100 Hz wrench, 79 Hz joints without velocities
    (
        "w100_j79_novel",
        {
            "seed": 5,
            "duration_s": 45.0,
            "wrench_hz": 100.0,
            "joint_hz": 79.0,
            "joint_velocities": False,
        },
    ),
    ("w1k_j500", {"seed": 6, "duration_s": 20.0}),
]


@pytest.fixture(scope="module", params=RATES, ids=[r[0] for r in RATES])
def analyzed(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[dict[str, Any], pl.DataFrame, pl.DataFrame, str]:
    name, sim = request.param
    tmp = tmp_path_factory.mktemp(name)
    truth = run_scenario("tool-translate", tmp / "s.mcap", **sim)
    out = tmp / "out"
    assert main(["analyze", str(tmp / "s.mcap"), "--out", str(out), "--no-rrd", "-q"]) == 0
    events = pl.read_csv(out / "events.csv")
    return truth, events, pl.read_csv(out / "errors.csv"), (out / "report.md").read_text()


def test_the_flange_only_translates() -> None:
    """The scenario's premise: the sensor's orientation never changes, so the tool's weight
    is a constant in the sensor frame (the bias's twin), while the flange moves decimetres."""
    spec, _ = tool_translate(seed=5, duration_s=20.0)
    phys = Physics(spec, np.random.default_rng(0))
    t = np.linspace(0.0, 20.0, 200)
    q, _, _ = spec.trajectory.state(t)
    poses = [phys.link_pose(UR5_JOINTS, qk, "ft_wrist") for qk in q]
    rot = np.array([r for r, _ in poses])
    pos = np.array([p for _, p in poses])
    assert np.abs(rot - rot[0]).max() < 1e-12
    assert (pos.max(axis=0) - pos.min(axis=0)).max() > 0.2


def test_no_event_where_only_the_velocity_changes(
    analyzed: tuple[dict[str, Any], pl.DataFrame, pl.DataFrame, str],
) -> None:
    truth, events, errors, report = analyzed
    assert len(truth["contacts"]) >= 2
    assert errors["detected"].all()
    assert len(events) == len(errors), "a false event, or a push split in several"
    m = re.search(r"RMS \|F\| ([0-9.]+) N", report)
    assert m is not None and float(m[1]) <= 1.2 * NOISE_FLOOR_F


def test_the_tools_mass_and_centre_from_its_inertia(
    analyzed: tuple[dict[str, Any], pl.DataFrame, pl.DataFrame, str],
) -> None:
    truth, _, _, report = analyzed
    m = re.search(
        r"the tool's mass from the session: ([0-9.]+) ± ([0-9.e-]+) kg \(URDF 0 kg\), centre "
        r"of mass \(([-0-9.e]+), ([-0-9.e]+), ([-0-9.e]+)\) m",
        report,
    )
    assert m is not None, report
    mass, sd = float(m[1]), float(m[2])
    true_mass = truth["tool"]["mass_kg"]
    assert 0.4 <= true_mass <= 1.2
    assert abs(mass - true_mass) <= 0.05 * true_mass
    assert 0 < sd < 0.02 * true_mass
    com = np.array([float(m[k]) for k in (3, 4, 5)])
    assert np.abs(com - truth["tool"]["com_sensor_m"]).max() <= 0.005
    assert "; used (as `--payload" in report
    assert re.search(r"  - ground truth: [0-9.]+ kg, .* mass error [-+][0-9.]+ %", report)


def test_light_pushes_that_last_are_not_taken_for_the_tool(tmp_path: Path) -> None:
    """Light pushes (1–2 N, 3 s each, 30 % of the session) on a probe the URDF gives no mass,
    at 100 Hz: before the tool is known the detection sees none of them, so the tool's fit
    had them in its collision-free frames and took them for the tool (0.344 kg for 0.4, its
    centre 17 mm off the axis; then none of the pushes was found). Stretches whose mean
    residual steps are left out of the fit."""
    sim = {"wrench_hz": 100.0, "joint_hz": 79.0, "joint_velocities": False}
    run_scenario(
        "light-push",
        tmp_path / "s.mcap",
        seed=2,
        duration_s=30.0,
        tool_mass=0.4,
        urdf_tool_mass=0.0,
        **sim,
    )
    out = tmp_path / "out"
    assert main(["analyze", str(tmp_path / "s.mcap"), "--out", str(out), "--no-rrd", "-q"]) == 0
    errors = pl.read_csv(out / "errors.csv")
    assert len(errors) == 3 and errors["detected"].all()
    assert len(pl.read_csv(out / "events.csv")) == 3
    report = (out / "report.md").read_text()
    m = re.search(r"the tool's mass from the session: ([0-9.]+) ± ", report)
    assert m is not None and abs(float(m[1]) - 0.4) <= 0.02
