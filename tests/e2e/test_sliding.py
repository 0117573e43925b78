"""Contacts that slide (issue 35): a hand wiping 4–6 cm along a link while the force
turns is not one point. Fitted in windows of its time, a point that moves is found, and the
contact is reported unlocalized rather than as one confident wrong point."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main
from ftlog.sim.scenarios import run_scenario
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def slid(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[dict[str, Any], pl.DataFrame, pl.DataFrame, Path]:
    tmp = tmp_path_factory.mktemp("sliding")
    truth = run_scenario("sliding", tmp / "s.mcap", seed=8, duration_s=20.0)
    out = tmp / "out"
    assert main(["analyze", str(tmp / "s.mcap"), "--out", str(out), "--no-rrd", "-q"]) == 0
    return truth, pl.read_csv(out / "events.csv"), pl.read_csv(out / "errors.csv"), out


def _path_distance(p: np.ndarray, contact: dict[str, Any]) -> float:
    """Distance (m) of ``p`` (link frame) from the contact's true path, a segment."""
    slide = np.asarray(contact["slide_link_m"])
    a = np.asarray(contact["p_link_m"]) - 0.5 * slide
    u = float(np.clip((p - a) @ slide / (slide @ slide), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + u * slide)))


def test_slides_are_found_and_few_left_as_a_wrong_point(
    slid: tuple[dict[str, Any], pl.DataFrame, pl.DataFrame, Path],
) -> None:
    """Five slides: without the windows' fits three were localized, two of them 24 and
    39 mm off their paths with r95 15 and 5 mm; with the windows compared on their link's
    points only, one was still localized 39 mm off its path (its later windows' lines too
    near-parallel to be localized). Each window's own fit is now also held against the
    whole's in that window's metric (``SLIDE_D2``): none is localized more than 20 mm off
    its path (issue 35's target)."""
    truth, events, errors, _ = slid
    contacts = truth["contacts"]
    assert len(contacts) == 5
    assert all(0.04 <= np.linalg.norm(c["slide_link_m"]) <= 0.06 for c in contacts)
    assert errors["detected"].all() and len(events) == len(errors)
    by_event = {r["event_id"]: r for r in events.iter_rows(named=True)}
    off = []
    for row in errors.iter_rows(named=True):
        ev = by_event[row["event_id"]]
        if ev["localized"]:
            p = np.array([ev["link_px_m"], ev["link_py_m"], ev["link_pz_m"]])
            off.append(_path_distance(p, contacts[row["contact_id"]]))
    assert all(d <= 0.02 for d in off)
    slides = [n for n in events["note"].to_list() if n and n.startswith("slides: fitted in 3")]
    assert len(slides) >= 2


def test_each_slide_has_its_track(
    slid: tuple[dict[str, Any], pl.DataFrame, pl.DataFrame, Path],
) -> None:
    """``events.csv`` flags the slides, ``tracks.parquet`` holds their points per window
    (``schemas/tracks.json``), in time order within the event, and report.md lists them."""
    _, events, _, out = slid
    tracks = pl.read_parquet(out / "tracks.parquet")
    schema = json.loads((ROOT / "schemas" / "tracks.json").read_text())
    assert tracks.columns == list(schema["columns"])
    flagged = events.filter(pl.col("slides"))
    assert flagged["event_id"].to_list() == sorted(set(tracks["event_id"].to_list()))
    assert not flagged["localized"].any()
    assert all(n.startswith("slides: ") for n in flagged["note"].to_list())
    for _, part in tracks.group_by("event_id"):
        assert len(part) >= 2 and part["t_ns"].is_sorted() and part["window"].is_sorted()
    report = (out / "report.md").read_text()
    assert "### Contacts that slide" in report


def test_a_fixed_point_held_for_seconds_is_not_taken_for_a_slide(tmp_path: Path) -> None:
    """Light pushes of 3 s on one point of the probe, oscillating at 10 Hz: their windows
    agree, and each is localized."""
    run_scenario("light-push", tmp_path / "s.mcap", seed=4, duration_s=20.0)
    assert (
        main(["analyze", str(tmp_path / "s.mcap"), "--out", str(tmp_path), "--no-rrd", "-q"]) == 0
    )
    events = pl.read_csv(tmp_path / "events.csv")
    assert len(events) == 2 and events["localized"].all()
