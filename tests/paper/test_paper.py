"""The paper's method, experiments and reproduction."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ftlog.cli.main import main
from ftlog.paper.method import localize_paper, pair_points, zeta
from tests.conftest import ROOT


def _pairs(p: np.ndarray, f1: np.ndarray, f2: np.ndarray):  # type: ignore[no-untyped-def]
    return f1, np.cross(p, f1), f2, np.cross(p, f2)


@pytest.mark.parametrize(
    ("f1", "f2", "plane"),
    [
        ([10.0, 1.0, 30.0], [10.0, 9.0, 31.0], 0),  # slopes differ most in XOY
        ([10.0, 2.0, 1.0], [10.0, 2.5, 20.0], 1),  # XOZ
        ([100.0, 10.0, 1.0], [100.0, 1.0, 10.0], 2),  # YOZ
    ],
)
def test_pair_points_exact_on_each_plane(f1: list[float], f2: list[float], plane: int) -> None:
    p = np.array([0.2, -0.1, 0.45])
    a, b, c, d = _pairs(p, np.array([f1]), np.array([f2]))
    got, planes = pair_points(a, b, c, d)
    assert planes[0] == plane
    np.testing.assert_allclose(got[0], p, atol=1e-12)


def test_parallel_pair_is_nan() -> None:
    p = np.array([0.2, -0.1, 0.45])
    f = np.array([[1.0, 2.0, 3.0]])
    got, _ = pair_points(*_pairs(p, f, 2 * f))
    assert np.isnan(got).all()


def test_least_error_search_picks_the_smallest_zeta() -> None:
    rng = np.random.default_rng(0)
    p = np.array([0.2, 0.07, 0.52])
    f = np.array([40.0, -20.0, 12.0]) + rng.normal(0, 5, (30, 3))
    m = np.cross(p, f) + rng.normal(0, 0.01, (30, 3))
    res = localize_paper(f, m)
    cands, _ = pair_points(f[:-1], m[:-1], f[1:], m[1:])
    z = 0.5 * (
        np.linalg.norm(zeta(cands, f[:-1], m[:-1]), axis=1)
        + np.linalg.norm(zeta(cands, f[1:], m[1:]), axis=1)
    )
    assert res.pair == int(np.nanargmin(z))
    np.testing.assert_allclose(res.p_sensor, cands[res.pair])


def test_paper_urdf_copies_are_equal() -> None:
    assert (ROOT / "fixtures/paper_3dof.urdf").read_text() == (
        ROOT / "ftlog/data/paper_3dof.urdf"
    ).read_text()


@pytest.mark.long
def test_check_fixtures_passes() -> None:
    assert main(["check", str(ROOT / "fixtures"), "-q"]) == 0


def test_check_reports_a_moved_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fx = tmp_path / "fixtures"
    (fx / "expected").mkdir(parents=True)
    shutil.copy(ROOT / "fixtures/paper_exp2_p10.mcap", fx)
    spec = json.loads((ROOT / "fixtures/expected/paper_exp2.json").read_text())
    res = spec["results"]["paper_exp2_p10.mcap"]
    res["events"][0]["peak_force_n"] += 1.0
    res["events"][0]["link"] = "link2"
    new = {
        "sessions": ["paper_exp2_p10.mcap"],
        "results": {"paper_exp2_p10.mcap": res},
        "omega": None,
    }
    (fx / "expected" / "one.json").write_text(json.dumps(new))
    assert main(["check", str(fx), "-q"]) == 1
    out = capsys.readouterr()
    lines = out.out.strip().splitlines()
    assert lines[0].startswith("one.json: paper_exp2_p10.mcap: events[0].peak_force_n: expected ")
    assert lines[0].endswith("(tolerance 0.05)")
    assert lines[1] == (
        "one.json: paper_exp2_p10.mcap: events[0].link: expected link2, got link3 (tolerance 0)"
    )
    assert out.err.strip() == "ftlog: error: 2 results moved past their tolerance"


@pytest.mark.long
def test_reproduce_paper_beats_the_paper(tmp_path: Path) -> None:
    """Issue 4's acceptance: ftlog's default method has a smaller position error than the
    paper reports in every row of Tables 2 and 3, and its worst is below 8.712 %."""
    pytest.importorskip("matplotlib")
    from ftlog.paper.reproduce import reproduce_paper

    res = reproduce_paper(tmp_path)
    assert res["ftlog_better_every_row"] is True
    # #35: never a point in free air: experiment 2's p04 and p06 lie 25.0 and 23.6 mm outside
    # the stand-in cylinder of link 2 (the paper gives no geometry; the cylinders are ours)
    assert res["ftlog_not_localized"] == ["Table 3 row 4", "Table 3 row 6"]
    worst = res["max_pos_pct"]
    assert isinstance(worst, dict)
    assert worst["ftlog (noisy)"] < 8.712
    assert worst["paper (reported)"] == pytest.approx(8.712, abs=1e-3)
    for name in (
        "README.md",
        "table2.csv",
        "table3.csv",
        "table4.csv",
        "figure11.png",
        "figure15.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
