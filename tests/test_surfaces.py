"""Each package's surface: what its ``__all__`` offers resolves, lazily (importing a package
imports none of its modules), from where its ``if TYPE_CHECKING:`` imports say; and no module
imports another's private names."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(
    ".".join(p.relative_to(ROOT).parent.parts) for p in (ROOT / "ftlog").rglob("__init__.py")
)
#: private names still imported across modules
KNOWN_PRIVATE: set[tuple[str, str, str]] = set()
#: modules a package takes names from that have no ``__all__`` yet
NO_ALL_YET: set[str] = set()


def _source(package: str) -> ast.Module:
    return ast.parse((ROOT / Path(*package.split(".")) / "__init__.py").read_text())


def _type_checking_imports(package: str) -> dict[str, str]:
    """Name: the module the package's ``if TYPE_CHECKING:`` block imports it from."""
    out: dict[str, str] = {}
    for node in _source(package).body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom) and imp.module, ast.unparse(imp)
                for alias in imp.names:
                    out[alias.asname or alias.name] = imp.module
    return out


def test_every_package_has_a_surface() -> None:
    assert "ftlog" in PACKAGES and "ftlog.io" in PACKAGES and len(PACKAGES) == 13
    for package in PACKAGES:
        mod = importlib.import_module(package)
        assert mod.__doc__ and mod.__doc__.strip(), package
        assert mod.__all__ and len(set(mod.__all__)) == len(mod.__all__), package


@pytest.mark.parametrize("package", PACKAGES)
def test_what_all_offers_resolves_from_its_module(package: str) -> None:
    mod = importlib.import_module(package)
    where = _type_checking_imports(package)
    offered = set(mod.__all__) - {"__version__"}
    assert set(where) == offered, package
    for name in mod.__all__:
        got = getattr(mod, name)
        if name in where and where[name] == package:  # a submodule offered as a module
            assert got is importlib.import_module(f"{package}.{name}"), (package, name)
        elif name in where:
            source = importlib.import_module(where[name])
            assert got is getattr(source, name), (package, name)
            # the module offers it too
            assert where[name] in NO_ALL_YET or name in source.__all__, (where[name], name)
        sub = ROOT / Path(*package.split(".")) / f"{name}.py"
        if sub.exists():  # a name that is also a submodule's: only the submodule itself
            assert isinstance(got, types.ModuleType), (package, name)
    assert offered <= set(dir(mod))
    with pytest.raises(AttributeError):
        _ = mod.no_such_name


@pytest.mark.parametrize("package", PACKAGES)
def test_importing_a_package_imports_none_of_its_modules(package: str) -> None:
    code = (
        f"import sys, {package}; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('ftlog', 'numpy', 'polars')))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    found = ast.literal_eval(run.stdout.strip())
    assert found == sorted({"ftlog", "ftlog._lazy", package}), found


def _private_imports() -> set[tuple[str, str, str]]:
    """(importing module, imported module, name) of every private name one ftlog module
    imports from another (``from m import _x``, or ``m._x`` of an imported module)."""
    out = set()
    for path in (ROOT / "ftlog").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        me = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        tree = ast.parse(path.read_text())
        aliases: dict[str, str] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ftlog"):
                for a in node.names:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
                    private = a.name.startswith("_") and not a.name.startswith("__")
                    if private and node.module != me:
                        out.add((me, str(node.module), a.name))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                out.add((me, aliases[node.value.id], node.attr))
    return out


def test_no_module_imports_another_modules_private_names() -> None:
    assert _private_imports() <= KNOWN_PRIVATE
