"""ftlog: collisions from six-axis force/torque sensor recordings.

The Python API (:mod:`ftlog.api`) does the CLI's work: :func:`read`, :func:`analyze`,
:func:`identify`, :func:`batch` and :func:`simulate`; results are polars DataFrames. Every
error ftlog raises on purpose is a :class:`FtlogError` (one subclass per layer). Both are
imported on first use, so that ``import ftlog`` (and the CLI) stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.api import Analysis, Session, analyze, batch, identify, read, simulate
    from ftlog.errors import (
        AnalysisError,
        ExportError,
        FtlogError,
        ModelError,
        ReaderError,
        SimulationError,
    )

__version__ = "0.1.0"
__all__ = [
    "Analysis",
    "AnalysisError",
    "ExportError",
    "FtlogError",
    "ModelError",
    "ReaderError",
    "Session",
    "SimulationError",
    "__version__",
    "analyze",
    "batch",
    "identify",
    "read",
    "simulate",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "api": "Analysis Session analyze batch identify read simulate",
        "errors": "AnalysisError ExportError FtlogError ModelError ReaderError SimulationError",
    },
)
