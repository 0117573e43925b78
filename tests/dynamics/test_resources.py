"""Where ``package://`` meshes are found: the layouts packages install in (an installed
wheel's ``share`` whose ``package.xml`` names another package than its folder, a catkin
``src`` tree, a colcon ``install/share`` tree, the package folder itself)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftlog.dynamics.resources import find_package, mesh_sources, package_paths, resolve_uri
from ftlog.dynamics.urdf import load_urdf
from tests.conftest import DATA

ERD = "package://example-robot-data/robots/ur_description/meshes/ur5/collision/base.stl"


def _pkg(folder: Path, name: str | None) -> Path:
    folder.mkdir(parents=True)
    if name is not None:
        (folder / "package.xml").write_text(f"<package><name>{name}</name></package>")
    return folder


def test_the_wheel_layout_is_found_by_folder_name() -> None:
    # tests/data is laid out as the example-robot-data wheel's cmeel.prefix/share: its
    # package.xml says example_robot_descriptions, its URDFs package://example-robot-data/
    assert "example_robot_descriptions" in (DATA / "example-robot-data/package.xml").read_text()
    p = resolve_uri(ERD, [DATA])
    assert p is not None and p.is_file()
    assert find_package("example_robot_descriptions", [DATA]) == DATA / "example-robot-data"


@pytest.mark.parametrize(
    "layout", ["catkin-src", "colcon-share", "package-itself", "package-itself-by-xml", "nested"]
)
def test_package_layouts(tmp_path: Path, layout: str) -> None:
    if layout == "catkin-src":  # ws/src/<repo>/<package>/package.xml
        pkg = _pkg(tmp_path / "ws/src/franka_ros/franka_description", "franka_description")
        root = tmp_path / "ws/src"
    elif layout == "colcon-share":  # install/share/<package>/package.xml
        pkg = _pkg(tmp_path / "install/share/franka_description", "franka_description")
        root = tmp_path / "install/share"
    elif layout == "package-itself":
        pkg = root = _pkg(tmp_path / "franka_description", None)
    elif layout == "package-itself-by-xml":  # a clone under another folder name
        pkg = root = _pkg(tmp_path / "checkout", "franka_description")
    else:  # a package whose folder name differs, two levels down
        pkg = _pkg(tmp_path / "a/b/fd", "franka_description")
        root = tmp_path
    (pkg / "meshes").mkdir()
    (pkg / "meshes/link0.stl").write_bytes(b"solid x\nendsolid x\n")
    uri = "package://franka_description/meshes/link0.stl"
    assert resolve_uri(uri, [root]) == pkg / "meshes/link0.stl"
    assert resolve_uri(uri.replace("package://", "model://"), [root]) == pkg / "meshes/link0.stl"
    assert find_package("other", [root]) is None


def test_first_path_wins_and_bad_names(tmp_path: Path) -> None:
    a = _pkg(tmp_path / "a/share/p", "p")
    _pkg(tmp_path / "b/share/p", "p")
    assert find_package("p", [tmp_path / "a/share", tmp_path / "b/share"]) == a
    for bad in ("", ".", "..", "x/y"):
        assert find_package(bad, [tmp_path]) is None
    assert resolve_uri("http://example.com/m.stl", [tmp_path]) is None
    assert resolve_uri("file://rel/m.stl", [], tmp_path) == tmp_path / "rel/m.stl"
    assert resolve_uri("file:///abs/m.stl", []) == Path("/abs/m.stl")
    assert resolve_uri("meshes/m.stl", [], tmp_path) == tmp_path / "meshes/m.stl"


def test_environment_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros1"))
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'pfx1'}:{tmp_path / 'pfx2'}")
    paths = package_paths([tmp_path / "given"])
    assert paths[:4] == [
        tmp_path / "given",
        tmp_path / "ros1",
        tmp_path / "pfx1/share",
        tmp_path / "pfx2/share",
    ]


def test_mesh_sources_say_where_each_package_came_from() -> None:
    urdf = load_urdf(DATA / "ur5_robot.urdf")
    (src,) = mesh_sources(urdf, [DATA])
    assert src.origin == "package://example-robot-data"
    assert src.folder == DATA / "example-robot-data"
    assert (src.found, src.named) == (7, 14)  # the collision meshes are here, not the visual
    assert src.line().startswith("package://example-robot-data: 7 of 14 found in `")
    (none,) = mesh_sources(urdf, [])
    assert (none.folder, none.found) == (None, 0)
    assert none.line() == (
        "package://example-robot-data: 0 of 14 found (not under any package path)"
    )
