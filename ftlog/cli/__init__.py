"""The command line: a thin layer over the library."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.cli import main

__all__ = ["main"]  # the module: ``ftlog.cli.main.main`` is the ``ftlog`` command

__getattr__, __dir__ = attach(__name__, {}, submodules=("main",))
