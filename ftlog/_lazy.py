"""A package's names imported from their modules on first use (PEP 562).

A package's ``__init__`` lists what it offers in ``__all__``, imports those names under
``if TYPE_CHECKING:`` (for mypy and editors) and gets its ``__getattr__`` and ``__dir__``
from :func:`attach`: importing the package imports none of its modules, so that a command
imports only what it uses (``import ftlog.io`` pulls neither polars nor rosbags).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any


def attach(
    package: str, names: Mapping[str, str], submodules: Iterable[str] = ()
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : mapping of str to str
        Each submodule (its name in the package) and the names of it the package offers,
        separated by spaces.
    submodules : iterable of str
        Submodules the package offers as modules.

    Returns
    -------
    getattr, dir : callable
        ``getattr(name)`` imports the submodule that holds ``name`` and returns it from
        there (AttributeError for a name the package does not offer); ``dir()`` lists the
        package's globals and the names it offers.
    """
    where = {name: module for module, offered in names.items() for name in offered.split()}
    modules = frozenset(submodules)

    def lazy_getattr(name: str) -> Any:
        if name in modules:
            return importlib.import_module(f"{package}.{name}")
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def lazy_dir() -> list[str]:
        return sorted({*vars(sys.modules[package]), *where, *modules})

    return lazy_getattr, lazy_dir
