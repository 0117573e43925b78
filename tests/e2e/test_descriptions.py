"""Robot descriptions as their packages install them (#34), end to end from the CLI.

Each layout is a real description laid out as a user's machine holds it:

- ``wheel``: the ``example-robot-data`` wheel's ``cmeel.prefix/share`` (``fixtures/share``:
  its ``package.xml`` says ``example_robot_descriptions``, the UR5's URDF says
  ``package://example-robot-data/``), the session's own ``/robot_description``;
- ``catkin``: a catkin workspace's ``src/`` holding a checkout of ``franka_ros``
  (``tests/data/franka/src``), the Panda arm and hand given as franka_description's own
  xacro (``--urdf panda.urdf.xacro --xacro-arg hand:=true --xacro-arg gazebo:=true``);
- ``colcon``: the same package as ``colcon build`` installs it (``install/share/
  franka_description``: ``package.xml``, ``meshes/``, ``robots/``, built here from the
  copied files), the session's own ``/robot_description``.

A short session of each robot is simulated (contacts on the collision meshes), analyzed with
``ftlog analyze … --package-path``, and checked against what the files say, read with other
tools than ftlog's: the meshes the URDF names (``xml.etree``) are found where the package
lies, every contact is found on its link, and each collision mesh is drawn in session.rrd
with the file's triangles (read back with rerun's own reader; the file with trimesh).
"""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import ftlog
from ftlog.cli.main import main
from ftlog.dynamics.xacro_run import expand
from ftlog.errors import SimulationError
from tests.conftest import DATA, ROOT

trimesh = pytest.importorskip("trimesh")

DURATION_S = 9.0  # two contacts (at 3.5 and 6.5 s), rest at both ends
WHEEL_SHARE = ROOT / "fixtures" / "share"  # the example-robot-data wheel's share/
ERD = WHEEL_SHARE / "example-robot-data"
CATKIN_SRC = DATA / "franka" / "src"  # a catkin workspace's src/
FRANKA = CATKIN_SRC / "franka_ros" / "franka_description"
XACRO = Path("robots/panda/panda.urdf.xacro")  # in the package
# hand: the Franka Hand on the flange (two fingers, prismatic); gazebo: the links'
# <inertial> (franka_description gives the links no mass without it) and a `world` root
FRANKA_ARGS = {"hand": "true", "gazebo": "true"}
_SOURCE = re.compile(r"^  - (package://\S+): (\d+) of (\d+) found in `([^`]+)`$", re.M)


def _xacro_args() -> list[str]:
    return [a for k, v in FRANKA_ARGS.items() for a in ("--xacro-arg", f"{k}:={v}")]


def _collision_meshes(urdf_text: str) -> dict[str, list[str]]:
    """Each link's collision mesh URIs, as the URDF's XML says."""
    out: dict[str, list[str]] = {}
    for link in ET.fromstring(urdf_text).iter("link"):
        uris = [m.get("filename", "") for m in link.findall("collision/geometry/mesh")]
        # placed as the file says: no origin, no scale (the drawn triangles are the file's)
        assert not link.findall("collision/origin") or not uris, link.get("name")
        assert all(m.get("scale") is None for m in link.findall("collision/geometry/mesh"))
        if uris:
            out[link.get("name", "")] = uris
    return out


def _all_meshes(urdf_text: str) -> set[str]:
    return {m.get("filename", "") for m in ET.fromstring(urdf_text).iter("mesh")}


def _rrd_meshes(rrd: Path) -> dict[str, np.ndarray]:
    """The Mesh3D entities of a recording and their vertex positions (V, 3), read with
    rerun's own reader."""
    from rerun_bindings import RrdReaderInternal

    reader = RrdReaderInternal(str(rrd))
    (entry,) = [e for e in reader.store_entries() if e.kind == "recording"]
    out: dict[str, np.ndarray] = {}
    for chunk in reader.store(entry).stream():
        batch = chunk.to_record_batch()
        if "Mesh3D:vertex_positions" not in batch.schema.names:
            continue
        col = batch.column("Mesh3D:vertex_positions")
        assert len(col) == 1  # static: one row
        out[str(chunk.entity_path)] = np.asarray(col[0].values.flatten()).reshape(-1, 3)
    return out


@dataclass
class Layout:
    """One analysis: the description's text, the package's folder, the outputs."""

    urdf_text: str
    package: Path  # the folder package://NAME/ must resolve to
    name: str  # NAME
    out: Path
    rc: int

    @property
    def report(self) -> str:
        return (self.out / "report.md").read_text(encoding="utf-8")

    def file(self, uri: str) -> Path:
        prefix = f"package://{self.name}/"
        assert uri.startswith(prefix), uri
        return self.package / uri[len(prefix) :]


def _analyze(session: Path, out: Path, *args: str) -> int:
    return main(["analyze", str(session), "--out", str(out), "-q", *args])


@pytest.fixture(scope="module")
def franka_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """franka_description's Panda with its hand, as ftlog's xacro support expands it from
    the catkin tree."""
    path = tmp_path_factory.mktemp("franka") / "panda.urdf"
    path.write_text(expand(FRANKA / XACRO, FRANKA_ARGS, [CATKIN_SRC]), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def franka_session(franka_urdf: Path) -> Path:
    session = franka_urdf.parent / "panda.mcap"
    truth = ftlog.simulate(
        "any-robot",
        session,
        robot_urdf=franka_urdf,
        duration_s=DURATION_S,
        package_paths=[CATKIN_SRC],
    )
    assert len(truth["contacts"]) == 2
    return session


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Layout:
    tmp = tmp_path_factory.mktemp("wheel")
    urdf = DATA / "ur5_robot.urdf"  # example-robot-data's, as the wheel installs it
    ftlog.simulate(
        "any-robot",
        tmp / "ur5.mcap",
        robot_urdf=urdf,
        duration_s=DURATION_S,
        package_paths=[WHEEL_SHARE],
    )
    rc = _analyze(tmp / "ur5.mcap", tmp / "out", "--package-path", str(WHEEL_SHARE))
    return Layout(urdf.read_text(encoding="utf-8"), ERD, "example-robot-data", tmp / "out", rc)


@pytest.fixture(scope="module")
def catkin(franka_session: Path, franka_urdf: Path) -> Layout:
    out = franka_session.parent / "catkin"
    rc = _analyze(
        franka_session,
        out,
        "--urdf",
        str(FRANKA / XACRO),
        *_xacro_args(),
        "--package-path",
        str(CATKIN_SRC),
    )
    return Layout(franka_urdf.read_text(encoding="utf-8"), FRANKA, "franka_description", out, rc)


@pytest.fixture(scope="module")
def colcon_share(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """install/share/franka_description as colcon (or catkin install) lays it out: what
    franka_description's CMakeLists.txt installs (meshes/, robots/) and its package.xml."""
    share = tmp_path_factory.mktemp("colcon") / "install" / "share"
    pkg = share / "franka_description"
    for part in ("meshes", "robots"):
        shutil.copytree(FRANKA / part, pkg / part)
    shutil.copy2(FRANKA / "package.xml", pkg / "package.xml")
    return share


@pytest.fixture(scope="module")
def colcon(franka_session: Path, franka_urdf: Path, colcon_share: Path) -> Layout:
    out = franka_session.parent / "colcon"
    rc = _analyze(franka_session, out, "--package-path", str(colcon_share))
    text = franka_urdf.read_text(encoding="utf-8")
    return Layout(text, colcon_share / "franka_description", "franka_description", out, rc)


LAYOUTS = ["wheel", "catkin", "colcon"]


@pytest.fixture(params=LAYOUTS)
def layout(request: pytest.FixtureRequest) -> Layout:
    out: Layout = request.getfixturevalue(request.param)
    return out


def test_the_analysis_runs_clean(layout: Layout) -> None:
    assert layout.rc == 0  # a missing visual mesh is a note, not a warning


def test_every_collision_mesh_is_found_where_the_package_lies(layout: Layout) -> None:
    named = _all_meshes(layout.urdf_text)
    here = {u for u in named if layout.file(u).is_file()}
    collision = {u for uris in _collision_meshes(layout.urdf_text).values() for u in uris}
    assert collision and collision <= here  # the meshes the analysis and the viewer use
    (line,) = _SOURCE.findall(layout.report)
    origin, found, of, folder = line
    assert origin == f"package://{layout.name}"
    assert (int(found), int(of)) == (len(here), len(named))
    assert Path(folder).resolve() == layout.package.resolve()
    if here == named:
        assert "every mesh the description names was found" in layout.report
    else:  # franka_description's visual meshes (.dae, 10.6 MB) are not in tests/data
        assert {u.rpartition("/")[0] for u in named - here} == {
            f"package://{layout.name}/meshes/visual"
        }
        assert f"{len(named - here)} of {len(named)} meshes" in layout.report


def test_the_wheel_finds_every_mesh_by_folder_name(wheel: Layout) -> None:
    # the package.xml names another package than the URDFs' package:// URIs
    assert "<name>example_robot_descriptions</name>" in (ERD / "package.xml").read_text()
    assert "package://example-robot-data: 14 of 14 found" in wheel.report


def test_the_catkin_tree_gives_the_robot_by_its_xacro(catkin: Layout) -> None:
    # franka_description at src/franka_ros/franka_description, found by its package.xml
    assert f"- URDF: {FRANKA / XACRO} (xacro) (robot `panda`)" in catkin.report
    assert "- joints (9): `panda_joint1`" in catkin.report  # the arm's 7, the hand's 2


def test_contacts_are_found_on_their_links(layout: Layout) -> None:
    errors = pl.read_csv(layout.out / "errors.csv")
    assert len(errors) == 2
    assert errors["link_est"].to_list() == errors["link_true"].to_list()
    assert errors["pos_err_m"].max() < 0.005  # type: ignore[operator]
    assert "contacts found: 2/2; false events: 0; link right: 2/2" in layout.report


def test_the_meshes_are_drawn_in_the_recording(layout: Layout) -> None:
    drawn = _rrd_meshes(layout.out / "session.rrd")
    meshes = _collision_meshes(layout.urdf_text)
    named = {f"/robot/{ln}/mesh_{k}" for ln, uris in meshes.items() for k in range(len(uris))}
    assert named == set(drawn)
    for ln, uris in meshes.items():
        for k, uri in enumerate(uris):
            # the file's triangles as trimesh reads it (these collisions have no origin)
            tri = trimesh.load(str(layout.file(uri)), force="mesh", process=False).triangles
            v = drawn[f"/robot/{ln}/mesh_{k}"]
            assert v.shape == (3 * len(tri), 3), (ln, uri)
            np.testing.assert_allclose(v, tri.reshape(-1, 3), atol=1e-6, err_msg=uri)


def test_the_xacro_expands_the_same_from_the_installed_share(
    franka_urdf: Path, colcon_share: Path
) -> None:
    # $(find franka_description) in the installed share: the same robot (xacro's header
    # comment names the file it expanded)
    text = expand(colcon_share / "franka_description" / XACRO, FRANKA_ARGS, [colcon_share])
    comment = re.compile(r"<!--.*?-->", re.S)
    assert comment.sub("", text) == comment.sub("", franka_urdf.read_text(encoding="utf-8"))


def test_the_simulator_asks_for_the_expanded_xacro(tmp_path: Path) -> None:
    # not "URDF: no <link> element": the xacro's arguments are the user's to give
    with pytest.raises(SimulationError, match=r"panda\.urdf\.xacro is a xacro: expand it first"):
        ftlog.simulate("any-robot", tmp_path / "s.mcap", robot_urdf=FRANKA / XACRO)
