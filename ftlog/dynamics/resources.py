"""Where a robot description's files are: ``package://NAME/…``, ``model://NAME/…``,
``file://`` URIs and relative paths, and ``$(find NAME)``, resolved through
``--package-path`` folders and the environment's (``ROS_PACKAGE_PATH``, the ``share``
folders of ``AMENT_PREFIX_PATH``, an installed ``example-robot-data`` wheel's prefix).

A package is found as the tools users already run find it (ROS 2's ament index, ROS 1's
rospack, Pinocchio's ``package_dirs``, yourdfpy, RViz's resource retriever):

- the package path is the package itself: its folder is named NAME, or its
  ``package.xml``'s ``<name>`` is NAME;
- a folder named NAME right under the package path (a ``share/`` folder of an install
  prefix, an installed wheel's ``cmeel.prefix/share``: ``example-robot-data``'s
  ``package.xml`` says ``example_robot_descriptions`` while its URDFs say
  ``package://example-robot-data/``);
- a folder at most ``MAX_DEPTH`` below it holding a ``package.xml`` whose ``<name>`` (or,
  lacking one, whose folder name) is NAME (a catkin or colcon workspace's ``src/``).

Nothing is fetched but a package path given as a URL (copied once, bounded): a URI that
does not resolve to a file here is reported missing.
"""

from __future__ import annotations

import os
import re
import sysconfig
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ftlog.dynamics.urdf import Urdf
from ftlog.errors import ModelError

__all__ = [
    "MAX_DEPTH",
    "PACKAGE_MAX_BYTES",
    "PACKAGE_MAX_FILES",
    "PACKAGE_SUFFIXES",
    "MeshSource",
    "description_file",
    "find_package",
    "mesh_report",
    "mesh_sources",
    "mesh_uris",
    "package_paths",
    "resolve_uri",
]

MAX_DEPTH = 4
_NAME = re.compile(rb"<name>\s*([^<\s]+)\s*</name>")
_SCHEMES = ("package://", "model://")  # model://: Gazebo's, resolved the same way


#: what of a package path at a URL is copied to be read: descriptions, their includes and
#: data, the meshes, and ``package.xml``
PACKAGE_SUFFIXES = (
    ".xml",
    ".urdf",
    ".xacro",
    ".yaml",
    ".yml",
    ".stl",
    ".dae",
    ".obj",
    ".ply",
    ".glb",
    ".gltf",
)
#: ... at most this many bytes of them, and this many files (a prefix of a whole bucket
#: given by mistake is refused, not copied)
PACKAGE_MAX_BYTES = 1 << 30
PACKAGE_MAX_FILES = 20_000


def package_paths(extra: Sequence[str | Path] = ()) -> list[Path]:
    """The folders to look for packages in, in order: ``--package-path`` folders (a URL,
    ``s3://bucket/ws/src``: its descriptions, meshes and ``package.xml`` copied once into a
    local folder, :func:`ftlog.storage.remote.local_tree`), those of ``ROS_PACKAGE_PATH``,
    ``<prefix>/share`` of each ``AMENT_PREFIX_PATH`` prefix, and the ``cmeel.prefix/share``
    of this Python's site-packages (where pip installs ``example-robot-data``) when there
    is one."""
    env = [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    ament = [
        str(Path(p) / "share")
        for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
        if p
    ]
    out = [_local(p) for p in [*extra, *env, *ament]]
    for site in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}:
        cmeel = Path(site) / "cmeel.prefix" / "share"
        if cmeel.is_dir() and cmeel not in out:
            out.append(cmeel)
    return out


def _local(path: str | Path) -> Path:
    """A package path as a local folder (a URL's packages copied)."""
    from ftlog.storage.url import is_url

    if not is_url(path):
        return Path(path)
    from ftlog.storage.remote import local_tree

    return local_tree(str(path), PACKAGE_SUFFIXES, PACKAGE_MAX_BYTES, PACKAGE_MAX_FILES)


def description_file(urdf: str | Path, packages: Sequence[str | Path] = ()) -> Path:
    """The local file of a robot model given as a path or a URL
    (:func:`~ftlog.dynamics.urdf.model_file`); a URL under a package path's URL is the file
    in that package path's copy, so that the includes beside it are there too."""
    from ftlog.dynamics.urdf import model_file
    from ftlog.storage.url import is_url

    if is_url(urdf):
        for p in packages:
            prefix = str(p).rstrip("/") + "/"
            if is_url(p) and str(urdf).startswith(prefix):
                found = _local(p) / str(urdf)[len(prefix) :]
                if found.is_file():
                    return found
                from ftlog.storage.url import redact

                raise ModelError(
                    f"{redact(str(urdf))}: not among the descriptions copied from the package "
                    f"path {redact(str(p))} (its {', '.join(PACKAGE_SUFFIXES)} files)"
                )
    return model_file(urdf)


def _shown(folder: Path) -> str:
    """A folder as the user gave it: a package path's URL where it was copied from one."""
    from ftlog.storage.remote import tree_url

    return tree_url(folder) or str(folder)


def _xml_name(folder: Path) -> str | None:
    """The ``<name>`` of ``folder/package.xml`` (its folder name when it has none); None
    when there is no ``package.xml``."""
    xml = folder / "package.xml"
    if not xml.is_file():
        return None
    try:
        m = _NAME.search(xml.read_bytes()[:65536])
    except OSError:
        m = None
    return m.group(1).decode("utf-8", "replace") if m else folder.name


def _packages(root: Path, depth: int = 0) -> Iterable[tuple[str, Path]]:
    name = _xml_name(root)
    if name is not None:
        yield name, root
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
    """The folder of package ``name`` under ``paths`` (the first path that has it, in the
    order of the module's text within a path), or None."""
    if not name or name in (".", "..") or "/" in name or "\\" in name:
        return None
    for root in paths:
        if not root.is_dir():
            continue
        if root.name == name or _xml_name(root) == name:
            return root
        if (root / name).is_dir():
            return root / name
        for pkg, folder in _packages(root):
            if pkg == name:
                return folder
    return None


def resolve_uri(
    uri: str,
    paths: Sequence[Path],
    base: Path | None = None,
    find: Callable[[str, Sequence[Path]], Path | None] = find_package,
) -> Path | None:
    """The local file a description's URI names: ``package://NAME/rel`` (or
    ``model://``), ``file:///abs``, or a path (relative to ``base``, the description's
    folder); None when it cannot be said. ``find`` looks packages up (a memo of
    :func:`find_package` for many URIs)."""
    for scheme in _SCHEMES:
        if uri.startswith(scheme):
            name, _, rel = uri[len(scheme) :].partition("/")
            folder = find(name, paths)
            return None if folder is None else folder / rel
    if uri.startswith("file://"):
        p = Path(uri[len("file://") :])
        return p if p.is_absolute() or base is None else base / p
    if "://" in uri:
        return None  # http:// and the like: never fetched
    p = Path(uri)
    return p if p.is_absolute() or base is None else base / p


@dataclass(frozen=True)
class MeshSource:
    """Where the meshes of one package (or scheme) came from: ``origin`` is
    ``package://NAME``, ``file://`` or ``relative``; ``folder`` the local folder they were
    found in (None: not found); ``found`` of ``named`` meshes are there."""

    origin: str
    folder: Path | None
    found: int
    named: int

    def line(self) -> str:
        if self.folder is None:
            return f"{self.origin}: 0 of {self.named} found (not under any package path)"
        return f"{self.origin}: {self.found} of {self.named} found in `{_shown(self.folder)}`"


def mesh_uris(urdf: Urdf) -> list[str]:
    """The meshes (URIs, sorted, each once) the description's collisions and visuals name."""
    return sorted(
        {
            g.mesh
            for link in urdf.links.values()
            for g in (*link.collisions, *link.visuals)
            if g.mesh
        }
    )


def _origin(uri: str) -> str:
    for scheme in _SCHEMES:
        if uri.startswith(scheme):
            return scheme + uri[len(scheme) :].partition("/")[0]
    return "file://" if uri.startswith("file://") else "relative"


def _found(
    urdf: Urdf, paths: Sequence[Path], base: Path | None
) -> tuple[dict[str, Path | None], Callable[[str, Sequence[Path]], Path | None]]:
    """Each mesh URI ``urdf`` names and the file it resolves to (None: not here), each
    package looked up once (and that lookup, to ask again)."""
    packages: dict[str, Path | None] = {}

    def find(name: str, where: Sequence[Path]) -> Path | None:
        if name not in packages:
            packages[name] = find_package(name, where)
        return packages[name]

    files = {}
    for uri in mesh_uris(urdf):
        p = resolve_uri(uri, paths, base, find)
        files[uri] = p if p is not None and p.is_file() else None
    return files, find


def mesh_sources(urdf: Urdf, paths: Sequence[Path], base: Path | None = None) -> list[MeshSource]:
    """Per package (or scheme) of the meshes ``urdf`` names, where they were found."""
    files, find = _found(urdf, paths, base)
    groups: dict[str, list[str]] = {}
    for m in files:
        groups.setdefault(_origin(m), []).append(m)
    out = []
    for origin, uris in groups.items():
        hits = [p for u in uris if (p := files[u]) is not None]
        folder: Path | None = None
        if origin.startswith(_SCHEMES):
            folder = find(origin.partition("://")[2], paths)
        elif hits:
            folder = Path(os.path.commonpath([str(p.parent) for p in hits]))
        out.append(MeshSource(origin, folder, len(hits), len(uris)))
    return out


def mesh_report(urdf: Urdf, paths: Sequence[Path], base: Path | None = None) -> str | None:
    """One line on the meshes the description names that are not here (None: all found,
    or no mesh named). Meshes are for the viewer and the surface; the dynamics never need
    them, so a missing one is a note, never an error."""
    files, _ = _found(urdf, paths, base)
    missing = [m for m, p in files.items() if p is None]
    if not missing:
        return None
    shown = ", ".join(missing[:3]) + ("…" if len(missing) > 3 else "")
    return (
        f"{len(missing)} of {len(files)} meshes the robot description names are not found "
        f"({shown}); give their package folders with --package-path (or ROS_PACKAGE_PATH)"
    )
