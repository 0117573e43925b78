"""The benchmark scripts still fit the code they measure (they run by hand, not in CI)."""

from __future__ import annotations

import importlib.util

from tests.conftest import ROOT


def test_the_timeline_wraps_stages_that_exist() -> None:
    """benchmarks/timeline.py wraps the analysis' stage functions by name: a renamed or
    removed one would stop it (as ``body_poses`` once did)."""
    spec = importlib.util.spec_from_file_location("timeline", ROOT / "benchmarks" / "timeline.py")
    assert spec is not None and spec.loader is not None
    timeline = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(timeline)
    missing = [
        f"{mod.__name__}.{name}"
        for mod, names in timeline.STAGES.items()
        for name in names
        if not callable(getattr(mod, name, None))
    ]
    assert not missing
