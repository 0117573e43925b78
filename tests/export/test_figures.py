"""The report's figures draw every event (issue 35): ``points.png`` left out the ninth of
the wrist probe's nine and every event not localized; each panel now draws the link's shapes
behind the lines of action."""

from __future__ import annotations

import pytest

from ftlog.contact.surface import Mesh
from ftlog.engine.result import Analysis
from ftlog.engine.stages import analyze
from tests.conftest import ROOT

WRIST = ROOT / "fixtures" / "wrist_probe.mcap"


@pytest.fixture(scope="module")
def wrist() -> Analysis:
    return analyze(WRIST)


def test_points_draws_every_event_over_its_links_shapes(wrist: Analysis) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.collections import PolyCollection

    from ftlog.export.figures import _plt, _points

    plt = _plt()
    fig = _points(wrist, plt)
    try:
        shown = [ax for ax in fig.axes if ax.get_visible()]
        assert len(wrist.localization.events) == 9 and len(shown) == 2 * 9  # two projections each
        titles = [ax.get_title() for ax in shown if ax.get_title()]
        assert titles == [f"event {e.event_id}: probe" for e in wrist.localization.events]
        assert wrist.robot.surfaces is not None
        probe = wrist.robot.surfaces.surface("probe")
        assert isinstance(probe, Mesh)
        for ax in shown:  # the probe's cylinder, projected, behind the lines
            shapes = [c for c in ax.collections if isinstance(c, PolyCollection)]
            assert len(shapes) == 1 and len(shapes[0].get_paths()) == len(probe.tri)
            assert shapes[0].get_zorder() < min(ln.get_zorder() for ln in ax.lines)
            assert len(ax.lines) > 3  # lines of action and the point
    finally:
        plt.close(fig)


def test_an_event_not_localized_is_drawn_in_its_likeliest_links_frame(wrist: Analysis) -> None:
    pytest.importorskip("matplotlib")
    from dataclasses import replace

    from ftlog.export.figures import _plt, _points

    plt = _plt()
    first = wrist.localization.events[0]
    loc = replace(first.loc, localized=False, link=None)
    a = replace(wrist, localization=replace(wrist.localization, events=[replace(first, loc=loc)]))
    fig = _points(a, plt)
    try:
        titles = [ax.get_title() for ax in fig.axes if ax.get_visible() and ax.get_title()]
        assert titles == [f"event {first.event_id}: probe (not localized)"]
    finally:
        plt.close(fig)
