"""Scoring against ground truth: position and force errors, the accuracy factor."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.metrics.calibration import LocalizedContact
    from ftlog.metrics.errors import accuracy_factor, contact_errors
    from ftlog.metrics.score import GROUND_TRUTH_METADATA, Score, load_truth

# score and calibration, functions named as their modules, are imported from those
__all__ = [
    "GROUND_TRUTH_METADATA",
    "LocalizedContact",
    "Score",
    "accuracy_factor",
    "contact_errors",
    "load_truth",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "calibration": "LocalizedContact",
        "errors": "accuracy_factor contact_errors",
        "score": "GROUND_TRUTH_METADATA Score load_truth",
    },
)
