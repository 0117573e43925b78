"""ftlog: collisions from six-axis force/torque sensor recordings.

The Python API (:mod:`ftlog.api`) does the CLI's work: :func:`read`, :func:`analyze`,
:func:`identify`, :func:`batch` and :func:`simulate`; results are polars DataFrames. It is
imported on first use, so that ``import ftlog`` (and the CLI) stays light.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["Analysis", "Session", "__version__", "analyze", "batch", "identify", "read", "simulate"]


def __getattr__(name: str) -> Any:
    if name in __all__ and name != "__version__":
        from ftlog import api

        return getattr(api, name)
    raise AttributeError(f"module 'ftlog' has no attribute {name!r}")
