"""Where a robot description's files are: ``package://NAME/…`` and ``file://`` URIs, and
``$(find NAME)``, resolved through ``--package-path`` folders and ``ROS_PACKAGE_PATH``.

A package is a folder holding a ``package.xml`` whose ``<name>`` (or, lacking one, whose
folder name) is NAME, found at most ``MAX_DEPTH`` folders below a package path (as a
colcon or catkin workspace's ``src`` lays them out). Nothing is fetched: a URI that does
not resolve to a file here is reported missing.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

from ftlog.dynamics.urdf import Urdf

MAX_DEPTH = 4
_NAME = re.compile(rb"<name>\s*([^<\s]+)\s*</name>")


def package_paths(extra: Sequence[str | Path] = ()) -> list[Path]:
    """``--package-path`` folders first, then those of ``ROS_PACKAGE_PATH``."""
    env = [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    return [Path(p) for p in [*extra, *env]]


def _packages(root: Path, depth: int = 0) -> Iterable[tuple[str, Path]]:
    xml = root / "package.xml"
    if xml.is_file():
        try:
            m = _NAME.search(xml.read_bytes()[:65536])
        except OSError:
            m = None
        yield (m.group(1).decode("utf-8", "replace") if m else root.name), root
        return  # packages do not nest
    if depth >= MAX_DEPTH:
        return
    try:
        kids = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError:
        return
    for kid in kids:
        yield from _packages(kid, depth + 1)


def find_package(name: str, paths: Sequence[Path]) -> Path | None:
    """The folder of package ``name`` under ``paths`` (first found), or None."""
    for root in paths:
        for pkg, folder in _packages(root):
            if pkg == name:
                return folder
    return None


def resolve_uri(uri: str, paths: Sequence[Path], base: Path | None = None) -> Path | None:
    """The local file a description's URI names: ``package://NAME/rel``, ``file:///abs``, or
    a path (relative to ``base``, the description's folder); None when it cannot be said."""
    if uri.startswith("package://"):
        name, _, rel = uri[len("package://") :].partition("/")
        folder = find_package(name, paths)
        return None if folder is None else folder / rel
    if uri.startswith("file://"):
        return Path(uri[len("file://") :])
    if "://" in uri:
        return None  # http:// and the like: never fetched
    p = Path(uri)
    return p if p.is_absolute() or base is None else base / p


def mesh_report(urdf: Urdf, paths: Sequence[Path], base: Path | None = None) -> str | None:
    """One line on the meshes the description names that are not here (None: all found,
    or no mesh named). Meshes are for the viewer and the surface; the dynamics never need
    them, so a missing one is a note, never an error."""
    names = sorted(
        {
            g.mesh
            for link in urdf.links.values()
            for g in (*link.collisions, *link.visuals)
            if g.mesh
        }
    )
    missing = [m for m in names if (p := resolve_uri(m, paths, base)) is None or not p.is_file()]
    if not missing:
        return None
    shown = ", ".join(missing[:3]) + ("…" if len(missing) > 3 else "")
    return (
        f"{len(missing)} of {len(names)} meshes the robot description names are not found "
        f"({shown}); give their package folders with --package-path (or ROS_PACKAGE_PATH)"
    )
