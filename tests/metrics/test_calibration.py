"""The calibration of the localization's confidence against ground truth (issue 35): the
chosen link's share in groups and the coverage of r95, in report.md when the truth is
known."""

from __future__ import annotations

from pathlib import Path

from ftlog.cli.main import main
from ftlog.metrics.calibration import LocalizedContact, calibration
from tests.conftest import ROOT


def test_calibration_counts_each_group() -> None:
    contacts = [
        LocalizedContact(0.99, 0.004, True, 0.001),
        LocalizedContact(0.95, 0.004, False, 0.107),  # confident and wrong: 26.75× its r95
        LocalizedContact(0.7, 0.010, True, 0.012),  # within 3× only
        LocalizedContact(0.5, 0.010, True, 0.002),
        LocalizedContact(0.3, 0.020, False, 0.030),
    ]
    rows = {r.label: r for r in calibration(contacts)}
    assert list(rows) == ["share ≥ 0.9", "0.5 ≤ share < 0.9", "share < 0.5", "all"]
    top = rows["share ≥ 0.9"]
    assert (top.n, top.right, top.within, top.within3) == (2, 1, 1, 1)
    assert abs(top.worst - 0.107 / 0.004) < 1e-9
    mid = rows["0.5 ≤ share < 0.9"]
    assert (mid.n, mid.right, mid.within, mid.within3) == (2, 2, 1, 2)
    low = rows["share < 0.5"]
    assert (low.n, low.right, low.within, low.within3) == (1, 0, 0, 1)
    everything = rows["all"]
    assert (everything.n, everything.right, everything.within, everything.within3) == (5, 3, 2, 4)


def test_the_report_shows_the_calibration(tmp_path: Path) -> None:
    """The wrist-probe fixture: nine contacts localized on the probe, eight within their
    r95 and the ninth 1.11× its r95 off."""
    session = ROOT / "fixtures" / "wrist_probe.mcap"
    assert main(["analyze", str(session), "--out", str(tmp_path), "--no-rrd", "-q"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "### Calibration of shares and r95" in report
    assert "| all | 9 | 9/9 | 8/9 | 9/9 | 1.11 |" in report
