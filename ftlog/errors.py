"""The error tree shared by every layer.

Each layer raises its own subclass of :class:`FtlogError`; the CLI catches ``FtlogError`` in
one place and prints it as one line.
"""

from __future__ import annotations

__all__ = [
    "AnalysisError",
    "ExportError",
    "FtlogError",
    "ModelError",
    "ReaderError",
    "SimulationError",
]


class FtlogError(Exception):
    """Base of every error ftlog raises on purpose (bad input, bad option)."""


class ReaderError(FtlogError):
    """A recording cannot be read (layer ``ftlog.io``)."""


class ModelError(FtlogError):
    """A robot model is missing, unparsable or does not fit the recording (``ftlog.dynamics``)."""


class AnalysisError(FtlogError):
    """The batch engine cannot run on this data (``ftlog.detect``, ``ftlog.contact``)."""


class ExportError(FtlogError):
    """An output cannot be written (layer ``ftlog.export``)."""


class SimulationError(FtlogError):
    """A simulated session cannot be made (``ftlog.sim``)."""
