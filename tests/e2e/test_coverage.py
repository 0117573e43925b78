"""Localization you can trust (#15), over a variety of simulated UR5 sessions whose contacts
lie on the collision meshes (tests/data): still and moving robots, pushes that turn and that
never do, 100 Hz without velocities, a noisy sensor, the robot's ordinary model error under
default options. The coverage of ``r95_m`` is the test: ≥ 90 % of the true points inside it,
none beyond 3× it, and never a localized point more than 20 mm off.
``benchmarks/localization.py`` runs the same rows over more seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

import ftlog
from ftlog.cli.main import main
from ftlog.sim.session import SensorNoise

DATA = Path(__file__).parents[1] / "data"

VARIETY: list[tuple[str, int, dict[str, Any]]] = [
    ("moving", 21, {}),
    ("moving-no-turn", 22, {"turn": False}),
    ("still-no-turn", 23, {"motion": "still", "turn": False}),
    ("still-turning", 24, {"motion": "still"}),
    ("w100-novel", 25, {"wrench_hz": 100.0, "joint_hz": 79.0, "joint_velocities": False}),
    ("model-error", 26, {"mass_error": 0.03, "com_error_m": 0.003}),
    (
        "noisy",
        27,
        {"noise": SensorNoise(force_sigma_n=0.5, moment_sigma_nm=0.03), "joint_noise_rad": 2e-5},
    ),
]


@pytest.fixture(scope="module")
def variety(tmp_path_factory: pytest.TempPathFactory) -> pl.DataFrame:
    """Every contact of the variety: its error, r95_m and whether it was localized."""
    tmp = tmp_path_factory.mktemp("variety")
    rows = []
    for name, seed, sim in VARIETY:
        path = tmp / f"{name}.mcap"
        ftlog.simulate("moving-6dof", path, seed=seed, duration_s=20.0, package_paths=[DATA], **sim)
        a = ftlog.analyze(path, package_path=[DATA])
        assert a.errors is not None
        j = a.errors.join(a.events, on="event_id", how="left").with_columns(row=pl.lit(name))
        rows.append(
            j.select("row", "link_true", "link_est", "link_ok", "pos_err_m", "r95_m", "localized")
        )
    return pl.concat(rows)


def test_every_contact_is_found_and_none_is_confidently_wrong(variety: pl.DataFrame) -> None:
    assert variety["localized"].null_count() == 0  # every contact has its event
    loc = variety.filter(pl.col("localized"))
    assert len(loc) >= 0.75 * len(variety)
    assert loc["pos_err_m"].max() <= 0.02
    assert loc["link_ok"].mean() >= 0.9  # type: ignore[operator]


def test_r95_holds_the_true_point(variety: pl.DataFrame) -> None:
    loc = variety.filter(pl.col("localized"))
    err, r95 = loc["pos_err_m"].to_numpy(), loc["r95_m"].to_numpy()
    assert np.isfinite(r95).all() and (r95 > 0).all()
    assert np.mean(err <= r95) >= 0.9
    assert np.all(err <= 3 * r95)


def test_moving_robot_on_its_meshes(variety: pl.DataFrame) -> None:
    """The issue's bar for a moving UR5 with an exact model, and with 3 % / 3 mm of model
    error under default options (identified on the session)."""
    for row, median in (("moving", 0.0015), ("model-error", 0.003)):
        d = variety.filter(pl.col("row") == row)
        assert d["localized"].all()
        assert d["pos_err_m"].median() <= median  # type: ignore[operator]
        assert d["link_ok"].all()
    moving = variety.filter(pl.col("row") == "moving")["pos_err_m"].to_numpy()
    assert np.percentile(moving, 90) <= 0.005


def test_steady_pushes_on_a_still_robot(variety: pl.DataFrame) -> None:
    """Pushes that never turn: each localized within 5 mm or flagged."""
    d = variety.filter((pl.col("row") == "still-no-turn") & pl.col("localized"))
    assert len(d) >= 1
    assert d["pos_err_m"].max() <= 0.005


def test_events_carry_the_evidence(tmp_path: Path) -> None:
    """events.csv from the CLI: r95_m, the link's share, whether the point is on the
    surface, and the runner-up on another link; report.md says what they are."""
    session = tmp_path / "s.mcap"
    ftlog.simulate("moving-6dof", session, seed=3, duration_s=10.0, package_paths=[DATA])
    out = tmp_path / "out"
    rc = main(["analyze", str(session), "--out", str(out), "--package-path", str(DATA), "-q"])
    assert rc in (0, 3)
    ev = pl.read_csv(out / "events.csv")
    for col in ("r95_m", "link_share", "on_surface", "runner_up_link", "runner_up_share"):
        assert col in ev.columns
    assert ev["on_surface"].all()
    assert ((ev["link_share"] > 0.5) & (ev["link_share"] <= 1.0)).all()
    assert (ev["r95_m"] >= ev["sigma_m"]).all()
    assert "runner_up" in (out / "report.md").read_text()


def test_a_share_of_steady_pushes(tmp_path: Path) -> None:
    """``ftlog simulate --no-turn SHARE``: that share of the contacts never turns, the others
    are the session without the option."""
    import json

    from mcap.reader import make_reader

    def turns(path: Path) -> list[float]:
        with path.open("rb") as f:
            meta = next(m for m in make_reader(f).iter_metadata() if m.name == "ftlog.ground_truth")
        return [c["turn_deg"] for c in json.loads(meta.metadata["json"])["contacts"]]

    for name, extra in (("all", []), ("half", ["--no-turn", "0.5"])):
        rc = main(["simulate", "moving-6dof", "--out", str(tmp_path / f"{name}.mcap"),
                   "--seed", "8", "--duration", "30", *extra])  # fmt: skip
        assert rc == 0
    a, b = turns(tmp_path / "all.mcap"), turns(tmp_path / "half.mcap")
    assert all(t > 0 for t in a)
    steady = [y == 0.0 for y in b]
    assert 0 < sum(steady) < len(b)
    assert all(x == y for x, y, s in zip(a, b, steady, strict=True) if not s)
