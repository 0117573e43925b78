"""The robot's surface (#15, part): ray entries into primitives and meshes, distances to a
mesh, checked against trimesh's own geometry (an independent implementation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from trimesh.triangles import closest_point

from ftlog.contact.surface import Mesh, entry, mesh_distance, mesh_entry
from ftlog.dynamics.urdf import Geometry, Pose, rpy_to_matrix

DATA = Path(__file__).parent / "data" / "example-robot-data" / "robots" / "ur_description"
FOREARM = DATA / "meshes" / "ur5" / "collision" / "forearm.stl"


def _pose() -> Pose:
    return Pose(rpy_to_matrix(0.3, -0.5, 1.2), np.array([0.05, -0.02, 0.1]))


@pytest.mark.parametrize(
    ("kind", "size", "make"),
    [
        ("box", (0.2, 0.1, 0.3), lambda s: trimesh.creation.box(extents=s)),
        ("sphere", (0.07,), lambda s: trimesh.creation.icosphere(subdivisions=6, radius=s[0])),
        ("cylinder", (0.05, 0.2), lambda s: trimesh.creation.cylinder(s[0], s[1], sections=256)),
    ],
)
def test_primitive_entries_equal_their_meshes(kind: str, size: tuple[float, ...], make) -> None:  # type: ignore[no-untyped-def]
    """Where a line enters a box, sphere or cylinder, solved analytically, against the same
    shape tessellated by trimesh and hit triangle by triangle."""
    pose = _pose()
    g = Geometry(kind, pose, size)
    tm = make(size)
    tri = tm.vertices[tm.faces] @ pose.rotation.T + pose.translation
    rng = np.random.default_rng(1)
    hits = mismatched = 0
    for _ in range(200):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        o = pose.translation + rng.uniform(-0.08, 0.08, 3) - 0.5 * d
        a, b = entry(g, o, d), mesh_entry(Mesh(tri), o, d)
        mismatched += (a is None) != (b is None)  # a tessellation grazes otherwise at the rim
        if a is not None and b is not None:
            hits += 1
            tol = 2e-3 if kind != "box" else 1e-9
            assert abs(a[0] - b[0]) <= tol
            assert float(a[1] @ b[1]) > 0.95
    assert hits > 40
    assert mismatched <= (0 if kind == "box" else 4)


def test_mesh_distance_is_trimesh_closest_point() -> None:
    tm = trimesh.load(str(FOREARM), force="mesh")
    tri = np.asarray(tm.vertices)[np.asarray(tm.faces)]
    rng = np.random.default_rng(2)
    for _ in range(20):
        p = rng.uniform(tm.bounds[0] - 0.05, tm.bounds[1] + 0.05)
        ref = np.linalg.norm(closest_point(tri, np.repeat(p[None], len(tri), 0)) - p, axis=1)
        assert mesh_distance(Mesh(tri), p) == pytest.approx(float(ref.min()), abs=1e-12)


def test_a_bad_mesh_is_left_out(tmp_path: Path) -> None:
    from ftlog.contact.surface import load_mesh

    bad = tmp_path / "x.stl"
    bad.write_bytes(b"solid x\nnot a facet\n")
    g = Geometry("mesh", Pose(), (1.0, 1.0, 1.0), mesh=str(bad))
    assert load_mesh(bad, g) is None or len(load_mesh(bad, g).tri) == 0  # type: ignore[union-attr]
    assert load_mesh(tmp_path / "missing.stl", g) is None
