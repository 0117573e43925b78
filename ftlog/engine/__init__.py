"""The batch engine in blocks: a session of any length read once, analyzed in overlapping
blocks of frames (vectorized inside each) with bounded memory, the state that crosses a
block's edges carried exactly."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.engine.run import Blocks, EngineSettings, analyze_blocks
    from ftlog.engine.source import can_stream

__all__ = ["Blocks", "EngineSettings", "analyze_blocks", "can_stream"]

__getattr__, __dir__ = attach(
    __name__,
    {
        "run": "Blocks EngineSettings analyze_blocks",
        "source": "can_stream",
    },
)
