"""The batch engine: one session end to end as named stages (read → normalize → model →
frames → compensate → detect → localize → score), vectorized over all its frames, held whole
in memory or, when too long for that, read once and analyzed in overlapping blocks on disk
with the state that crosses a block's edges carried exactly."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.engine.checks import FAR_EXCESS, check_options
    from ftlog.engine.choices import AUTO_IDENTIFY_FRAMES, Decided, Hooks, Progress, decide
    from ftlog.engine.localize import EventWindow, localize_all
    from ftlog.engine.result import Analysis, EventResult, RobotSeries, Series
    from ftlog.engine.run import Blocks, EngineSettings, analyze_blocks
    from ftlog.engine.source import can_stream
    from ftlog.engine.stages import analyze, analyze_recording, score_events
    from ftlog.engine.view import frame_columns, table_batches

__all__ = [
    "AUTO_IDENTIFY_FRAMES",
    "FAR_EXCESS",
    "Analysis",
    "Blocks",
    "Decided",
    "EngineSettings",
    "EventResult",
    "EventWindow",
    "Hooks",
    "Progress",
    "RobotSeries",
    "Series",
    "analyze",
    "analyze_blocks",
    "analyze_recording",
    "can_stream",
    "check_options",
    "decide",
    "frame_columns",
    "localize_all",
    "score_events",
    "table_batches",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "stages": "analyze analyze_recording score_events",
        "choices": "AUTO_IDENTIFY_FRAMES Decided Hooks Progress decide",
        "result": "Analysis EventResult RobotSeries Series",
        "checks": "FAR_EXCESS check_options",
        "localize": "EventWindow localize_all",
        "view": "frame_columns table_batches",
        "run": "Blocks EngineSettings analyze_blocks",
        "source": "can_stream",
    },
)
