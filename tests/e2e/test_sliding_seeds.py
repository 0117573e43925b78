"""Sliding contacts over several sessions (issue 35, item 5): no contact that slides 4–6 cm
along its link while the force turns is localized more than 20 mm off its path. On main
before each window's own fit was held against the whole's, 4 of the 21 slides of these
three sessions were localized, 20–33 mm off their paths with r95 7–18 mm."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import ftlog
from ftlog.sim.scenarios import run_scenario

#: three sessions simulated and analyzed: with the long end-to-end runs (CI runs them)
pytestmark = pytest.mark.long

SEEDS = (1, 2, 3)


def _path_distance(p: np.ndarray, contact: dict[str, Any]) -> float:
    """Distance (m) of ``p`` (link frame) from the contact's true path, a segment."""
    slide = np.asarray(contact["slide_link_m"])
    a = np.asarray(contact["p_link_m"]) - 0.5 * slide
    u = float(np.clip((p - a) @ slide / (slide @ slide), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + u * slide)))


@pytest.fixture(scope="module")
def slides(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[dict[str, Any], Any]]:
    tmp = tmp_path_factory.mktemp("slides")
    out = []
    for seed in SEEDS:
        path = tmp / f"s{seed}.mcap"
        truth = run_scenario("sliding", path, seed=seed, duration_s=30.0)
        out.append((truth, ftlog.analyze(path)))
    return out


def test_no_slide_is_localized_off_its_path(slides: list[tuple[dict[str, Any], Any]]) -> None:
    n, off = 0, []
    for truth, a in slides:
        assert a.errors is not None and a.errors["detected"].all()
        events = {r["event_id"]: r for r in a.events.iter_rows(named=True)}
        for row in a.errors.iter_rows(named=True):
            n += 1
            ev = events[row["event_id"]]
            if not ev["localized"]:
                continue
            c = truth["contacts"][row["contact_id"]]
            p = np.array([ev["link_px_m"], ev["link_py_m"], ev["link_pz_m"]])
            off.append(_path_distance(p, c) if ev["link"] == c["link"] else float("inf"))
    assert n == 21
    assert all(d <= 0.02 for d in off), off


def test_slides_are_said_to_slide(slides: list[tuple[dict[str, Any], Any]]) -> None:
    """Most of them are found to slide (a track in tracks.parquet), the rest are left
    unlocalized for near-parallel lines."""
    flagged = sum(int(a.events["slides"].sum()) for _, a in slides)
    assert flagged >= 10
