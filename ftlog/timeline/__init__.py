"""Time lines: estimate what the recording samples (joint clocks, velocities, accelerations
with their steps and kinks, continuous joints unwrapped, sliding contacts) and put the joint
states on the wrench's clock as one frame table (:func:`~ftlog.timeline.frames.build_frames`),
held whole or in blocks on disk (:mod:`~ftlog.timeline.store`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.timeline.frames import WRENCH_COLS, FramePlan, Frames, build_frames
    from ftlog.timeline.store import FrameStore, MemoryStore, Store, StoreColumn, column
    from ftlog.timeline.wrap import unwrap_continuous

__all__ = [
    "WRENCH_COLS",
    "FramePlan",
    "FrameStore",
    "Frames",
    "MemoryStore",
    "Store",
    "StoreColumn",
    "build_frames",
    "column",
    "unwrap_continuous",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "frames": "WRENCH_COLS FramePlan Frames build_frames",
        "store": "FrameStore MemoryStore Store StoreColumn column",
        "wrap": "unwrap_continuous",
    },
)
