"""Shares that claim too much (issue 35, item 3): a still UR5 pushed by forces that never
turn, each push's line of action entering its own link's collision mesh and another
link's too (``ftlog simulate moving-6dof --motion still --no-turn --two-entry``). The
wrench gives the line, not the point along it, so the shares must be the prior's (equal
per entry, less beyond the friction cone or without room for an obstacle) and r95 must
hold every entry a share is left to. Then the reliability of shares and r95 over a small
matrix: still and moving, with and without the meshes. Everything is checked against the
simulator's ground truth (errors.csv, the truth in the MCAP's metadata)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

import ftlog

DATA = Path(__file__).parents[1] / "data"

#: 30 s sessions of nine pushes each; seeds 4 and 14 hold pushes whose true entry lies at
#: a coarse mesh's chamfer (the true link's share was 0.05 and 0.01)
TWO_ENTRY_SEEDS = (4, 14)


def _rows(a: Any, name: str) -> pl.DataFrame:
    """Every contact: its errors against the truth, its event's columns, and the share of
    its true link among its event's hypotheses."""
    assert a.errors is not None
    shares = {}
    for ev in a.result.localization.events:
        by_link: dict[str, float] = {}
        for h in ev.loc.hypotheses:
            by_link[h.link] = by_link.get(h.link, 0.0) + h.share
        shares[ev.event_id] = by_link
    err = a.errors.with_columns(pl.col("pos_err_m").cast(pl.Float64))
    true_share = [
        shares.get(e, {}).get(link, 0.0) if e is not None else float("nan")
        for e, link in zip(err["event_id"], err["link_true"], strict=True)
    ]
    j = err.join(a.events, on="event_id", how="left")
    return j.select(
        pl.lit(name).alias("row"),
        "contact_id",
        "link_true",
        "link_ok",
        "pos_err_m",
        pl.col("r95_m").cast(pl.Float64),
        pl.col("link_share").cast(pl.Float64),
        "localized",
        pl.Series("true_share", true_share, dtype=pl.Float64),
    )


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> tuple[pl.DataFrame, str]:
    """The two-entry sessions' contacts, and the first one's report.md."""
    tmp = tmp_path_factory.mktemp("two_entry")
    rows, report = [], ""
    for seed in TWO_ENTRY_SEEDS:
        path = tmp / f"te{seed}.mcap"
        ftlog.simulate(
            "moving-6dof",
            path,
            seed=seed,
            duration_s=30.0,
            motion="still",
            turn=False,
            two_entry=True,
            package_paths=[DATA],
        )
        a = ftlog.analyze(path, package_path=[DATA])
        rows.append(_rows(a, f"two-entry-{seed}"))
        if not report:
            a.save(tmp / f"out{seed}", rrd=False)
            report = (tmp / f"out{seed}" / "report.md").read_text()
    return pl.concat(rows), report


@pytest.fixture(scope="module")
def two_entry(sessions: tuple[pl.DataFrame, str]) -> pl.DataFrame:
    return sessions[0]


@pytest.fixture(scope="module")
def matrix(tmp_path_factory: pytest.TempPathFactory, two_entry: pl.DataFrame) -> pl.DataFrame:
    """The two-entry sessions beside a still robot's ordinary steady pushes and a moving
    robot's turning ones, with the meshes and without (the links known by their skeleton)."""
    tmp = tmp_path_factory.mktemp("matrix")
    rows = [two_entry]
    for name, seed, sim, meshes in (
        ("still-no-turn-meshes", 31, {"motion": "still", "turn": False}, True),
        ("moving-meshes", 32, {}, True),
        ("moving-skeleton", 33, {}, False),
    ):
        path = tmp / f"{name}.mcap"
        ftlog.simulate("moving-6dof", path, seed=seed, duration_s=15.0, package_paths=[DATA], **sim)
        a = ftlog.analyze(path, package_path=[DATA]) if meshes else ftlog.analyze(path)
        rows.append(_rows(a, name))
    return pl.concat(rows)


def test_the_simulator_makes_two_entry_pushes(two_entry: pl.DataFrame) -> None:
    assert len(two_entry) == 9 * len(TWO_ENTRY_SEEDS)
    assert two_entry["localized"].null_count() == 0  # every push found


def test_shares_of_two_entries_are_the_priors(two_entry: pl.DataFrame) -> None:
    """The wrench cannot tell a line's entries apart and the simulated pushes are all within
    the friction cone with room in front: the true link keeps about an equal part (the
    lines enter two to four places; a fifth at least), never the 1-12 % it had when the
    incidence was taken from a chamfer's other face."""
    assert two_entry["true_share"].min() >= 0.2  # type: ignore[operator]
    # and the shares say so: few of these pushes are put on one link with 90 % or more
    assert (two_entry["link_share"] >= 0.9).mean() <= 0.25  # type: ignore[operator]


def test_two_entries_are_localized_only_with_an_r95_that_holds_the_truth(
    two_entry: pl.DataFrame,
) -> None:
    loc = two_entry.filter(pl.col("localized"))
    assert loc["link_ok"].all()
    assert (loc["pos_err_m"] <= loc["r95_m"]).all()
    # an entry on another link with a share of its own is never left out of r95
    left = two_entry.filter(~pl.col("localized"))
    assert (left["r95_m"] > 0.02).all()


def test_report_names_the_prior(sessions: tuple[pl.DataFrame, str]) -> None:
    report = sessions[1]
    assert "the force never turned, so the wrench gives the line of action" in report
    assert "equal per entry" in report


def test_reliability_of_shares_and_r95(matrix: pl.DataFrame) -> None:
    """Issue 35's reliability diagram: among localized contacts with a share of 0.9 or
    more, at least 95 % on the right link; r95 holding at least 90 % of the true points,
    with the meshes and without, and none beyond 3× r95."""
    loc = matrix.filter(pl.col("localized"))
    sure = loc.filter(pl.col("link_share") >= 0.9)
    assert len(sure) >= 8
    assert sure["link_ok"].mean() >= 0.95  # type: ignore[operator]
    for meshes in (True, False):
        part = loc.filter(pl.col("row").str.ends_with("skeleton") != meshes)
        assert len(part) >= 3
        err, r95 = part["pos_err_m"].to_numpy(), part["r95_m"].to_numpy()
        assert np.mean(err <= r95) >= 0.9
        assert np.all(err <= 3 * r95)
