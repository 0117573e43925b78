"""Simulated sessions with known ground truth (optional extra ftlog[sim], Pinocchio physics)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.sim.motion import ContactSpec, RampTrajectory
    from ftlog.sim.scenarios import (
        PAPER_SCENARIOS,
        SCENARIOS,
        bundled_urdf,
        random_perpendicular,
        run_scenario,
        unit_vector,
    )
    from ftlog.sim.session import SensorNoise, SessionSpec, simulate

__all__ = [
    "PAPER_SCENARIOS",
    "SCENARIOS",
    "ContactSpec",
    "RampTrajectory",
    "SensorNoise",
    "SessionSpec",
    "bundled_urdf",
    "random_perpendicular",
    "run_scenario",
    "simulate",
    "unit_vector",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "motion": "ContactSpec RampTrajectory",
        "scenarios": (
            "PAPER_SCENARIOS SCENARIOS bundled_urdf random_perpendicular run_scenario unit_vector"
        ),
        "session": "SensorNoise SessionSpec simulate",
    },
)
