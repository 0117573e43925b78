"""Never a point in free air (issue 35): a contact whose lines of action meet outside every
shape of its link, by more than the shapes' tolerance, is moved to where its line of action
enters the shapes (its r95 grown by the move) or reported unlocalized, never localized
there."""

from __future__ import annotations

import re

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.contact.geometry import distance_to_link
from ftlog.contact.localize import LocalizeSettings, localize
from ftlog.contact.surface import Surfaces
from ftlog.dynamics.model import RobotModel, build_model
from ftlog.dynamics.urdf import parse_urdf
from ftlog.sim.scenarios import bundled_urdf, run_scenario, with_probe_length

TOLERANCE_M = 0.01  # the primitives' default (--shape-tolerance)
RECORDED_LENGTH_M = 0.12  # the recorded URDF's probe; the real one is 0.15 m long


@pytest.fixture(scope="module")
def short_probe(tmp_path_factory: pytest.TempPathFactory) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Pushes within 15 mm of the probe's end, analyzed with a description whose probe is
    30 mm shorter: their true points are 15–30 mm past its recorded end."""
    tmp = tmp_path_factory.mktemp("short_probe")
    run_scenario(
        "wrist-probe",
        tmp / "s.mcap",
        seed=31,
        duration_s=13.0,
        near_end=True,
        urdf_probe_length=RECORDED_LENGTH_M,
    )
    out = tmp / "out"
    assert main(["analyze", str(tmp / "s.mcap"), "--out", str(out), "--no-rrd", "-q"]) == 0
    return pl.read_csv(out / "events.csv"), pl.read_csv(out / "errors.csv")


def test_no_point_localized_outside_the_recorded_shapes(
    short_probe: tuple[pl.DataFrame, pl.DataFrame],
) -> None:
    events, errors = short_probe
    assert len(errors) >= 3 and errors["detected"].all() and len(events) == len(errors)
    urdf = parse_urdf(with_probe_length(bundled_urdf("ur5_wrist_probe.urdf"), RECORDED_LENGTH_M))
    for row in events.iter_rows(named=True):
        if row["localized"]:
            p = np.array([row["link_px_m"], row["link_py_m"], row["link_pz_m"]])
            assert distance_to_link(urdf, row["link"], p)[0] <= TOLERANCE_M + 1e-6, row
        else:
            assert "outside probe's shapes" in row["note"], row["note"]
    assert not events["localized"].any()  # every true point is 15–30 mm past the end


def _lines(p_sensor: np.ndarray, toward: np.ndarray, k: int = 200) -> tuple[np.ndarray, ...]:
    """Frames of a push at ``p_sensor`` whose force, about ``toward`` (a unit vector), turns
    ±17° and swells (5.5 N at its peak), with 0.05 N and 2 mN·m of noise: (q, F, M)."""
    rng = np.random.default_rng(0)
    ang = np.linspace(-0.3, 0.3, k)
    side = np.cross(toward, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0, 1.0, 0])
    up = np.cross(toward, side)
    d = toward[None] * np.cos(ang)[:, None] + (0.5 * side[None] + up[None]) * np.sin(ang)[:, None]
    d /= np.linalg.norm(d, axis=1)[:, None]
    f = d * (5.0 * np.sin(np.linspace(0.05, np.pi - 0.05, k)) ** 2 + 0.5)[:, None]
    q = np.tile([0.2, -1.3, 1.5, -1.4, -1.5, 0.3], (k, 1))
    m = np.cross(p_sensor, f) + rng.normal(0.0, 0.002, f.shape)
    return q, f + rng.normal(0.0, 0.05, f.shape), m


@pytest.fixture(scope="module")
def probe() -> tuple[RobotModel, Surfaces]:
    urdf = parse_urdf(bundled_urdf("ur5_wrist_probe.urdf"))
    return build_model(urdf, "ft_wrist"), Surfaces(urdf)


def test_lines_past_the_probes_end_are_not_localized(probe: tuple[RobotModel, Surfaces]) -> None:
    """Lines meeting 40 mm past the probe's end (the real wrist-probe bags' light push) that
    enter none of its shapes: unlocalized, saying why (before: on the cylinder's side
    plane extended past its end, r95 2.3 mm)."""
    model, surfaces = probe
    q, f, m = _lines(np.array([0.014, 0.0, 0.21]), np.array([-1.0, 0.0, 0.0]))
    loc = localize(model, q, f, m, 100, LocalizeSettings(), 0.05, 0.002, surfaces)
    assert not loc.localized and loc.link is None
    assert re.match(
        r"off the body: the lines meet (39|40|41) mm outside probe's shapes", loc.reason
    )


def test_lines_beside_the_probe_are_moved_onto_it(probe: tuple[RobotModel, Surfaces]) -> None:
    """Lines meeting 13 mm beside the probe's side (beyond the 10 mm tolerance), the force
    pushing into it: the point goes where the line of action enters the cylinder, and r95
    grows by the move so that it covers where the lines met."""
    model, surfaces = probe
    p_true = np.array([0.025, 0.0, 0.1])
    q, f, m = _lines(p_true, np.array([-1.0, 0.0, 0.0]))
    loc = localize(model, q, f, m, 100, LocalizeSettings(), 0.05, 0.002, surfaces)
    assert loc.localized and loc.link == "probe" and loc.on_surface
    assert abs(np.hypot(loc.p_link[0], loc.p_link[1]) - 0.012) < 1e-4  # on the side
    moved = float(np.linalg.norm(loc.p_sensor - p_true))
    assert 0.012 <= moved <= 0.015 and loc.r95_m >= moved
    assert re.search(r"outside probe's shapes \(tolerance 10 mm\): moved 1[34] mm onto", loc.note)
