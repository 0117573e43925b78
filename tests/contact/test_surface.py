"""The robot's surface (#15): ftlog's triangles for every shape (primitives tessellated by
trimesh, meshes read by it) against exact geometry — primitives solved analytically here,
as the oracle — and against trimesh's own closest points; the projection in a fit's metric
against brute force."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from numpy.typing import NDArray
from trimesh.triangles import closest_point

from ftlog.contact.evidence import EvidenceSettings, plane_update, radius95, surface_hypotheses
from ftlog.contact.surface import (
    Mesh,
    closest_in_metric,
    mesh_distance,
    mesh_entry,
    tessellate,
)
from ftlog.dynamics.urdf import Geometry, Pose, rpy_to_matrix

F64 = NDArray[np.float64]
DATA = Path(__file__).parents[1] / "data" / "example-robot-data" / "robots" / "ur_description"
FOREARM = DATA / "meshes" / "ur5" / "collision" / "forearm.stl"


def _slab(x0: float, u: float, lo: float, hi: float) -> tuple[float, float]:
    if abs(u) < 1e-12:
        return (-math.inf, math.inf) if lo <= x0 <= hi else (math.inf, -math.inf)
    a, b = (lo - x0) / u, (hi - x0) / u
    return (a, b) if a <= b else (b, a)


def entry(g: Geometry, o: F64, d: F64) -> tuple[float, F64] | None:
    """The oracle: where the line ``o + λ d`` (link frame, ``d`` unit) enters the exact
    shape ``g`` along ``+d``, solved analytically (a sphere and a cylinder's side by the
    quadratic, a box and the caps by slabs): (λ, the outward normal there)."""
    r, t = g.link_T_geom.rotation, g.link_T_geom.translation
    x0, u = r.T @ (o - t), r.T @ d
    if g.kind == "sphere":
        rad = g.size[0]
        b = float(x0 @ u)
        c = float(x0 @ x0) - rad * rad
        disc = b * b - c
        if disc < 0:
            return None
        lam = -b - math.sqrt(disc)
        return lam, r @ ((x0 + lam * u) / rad)
    if g.kind == "box":
        half = np.asarray(g.size, dtype=float) / 2
        spans = [_slab(float(x0[i]), float(u[i]), -half[i], half[i]) for i in range(3)]
        lo = max(s[0] for s in spans)
        hi = min(s[1] for s in spans)
        if lo > hi or not math.isfinite(lo):
            return None
        axis = int(np.argmax([s[0] for s in spans]))
        n = np.zeros(3)
        n[axis] = -math.copysign(1.0, float(u[axis]))
        return lo, r @ n
    if g.kind == "cylinder":
        rad, length = g.size
        a = float(u[0] ** 2 + u[1] ** 2)
        if a < 1e-12:  # along the axis: only the caps
            if math.hypot(float(x0[0]), float(x0[1])) > rad:
                return None
            side: tuple[float, float] = (-math.inf, math.inf)
        else:
            b = float(x0[0] * u[0] + x0[1] * u[1])
            c = float(x0[0] ** 2 + x0[1] ** 2) - rad * rad
            disc = b * b - a * c
            if disc < 0:
                return None
            sq = math.sqrt(disc)
            side = ((-b - sq) / a, (-b + sq) / a)
        caps = _slab(float(x0[2]), float(u[2]), -length / 2, length / 2)
        lo, hi = max(side[0], caps[0]), min(side[1], caps[1])
        if lo > hi or not math.isfinite(lo):
            return None
        p = x0 + lo * u
        if caps[0] >= side[0]:  # enters through a cap
            n = np.array([0.0, 0.0, -math.copysign(1.0, float(u[2]))])
        else:
            n = np.array([p[0], p[1], 0.0]) / rad
        return lo, r @ n
    return None


def _pose() -> Pose:
    return Pose(rpy_to_matrix(0.3, -0.5, 1.2), np.array([0.05, -0.02, 0.1]))


@pytest.mark.parametrize(
    ("kind", "size", "tol"),
    # tolerances: the sagitta of an icosphere's faces (subdivision 4) and of 64 sections
    [("box", (0.2, 0.1, 0.3), 1e-9), ("sphere", (0.07,), 8.5e-5), ("cylinder", (0.05, 0.2), 7e-5)],
)
def test_tessellated_primitives_are_the_exact_shapes(
    kind: str, size: tuple[float, ...], tol: float
) -> None:
    """Where a line enters ftlog's triangles of a box, sphere or cylinder, against the exact
    shape solved analytically: within the tessellation's own error."""
    pose = _pose()
    g = Geometry(kind, pose, size)
    mesh = tessellate(g)
    assert mesh is not None
    rng = np.random.default_rng(1)
    hits = mismatched = 0
    for _ in range(300):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        o = pose.translation + rng.uniform(-0.08, 0.08, 3) - 0.5 * d
        a, b = entry(g, o, d), mesh_entry(mesh, o, d)
        mismatched += (a is None) != (b is None)  # a tessellation grazes otherwise at the rim
        if a is not None and b is not None:
            hits += 1
            # apart along the normal by at most the tessellation's sagitta
            assert abs(a[0] - b[0]) * abs(float(d @ a[1])) <= tol
            assert float(a[1] @ b[1]) > 0.95
    assert hits > 60
    assert mismatched <= (0 if kind == "box" else 6)


def test_mesh_distance_is_trimesh_closest_point() -> None:
    tm = trimesh.load(str(FOREARM), force="mesh")
    tri = np.asarray(tm.vertices)[np.asarray(tm.faces)]
    rng = np.random.default_rng(2)
    for _ in range(20):
        p = rng.uniform(tm.bounds[0] - 0.05, tm.bounds[1] + 0.05)
        ref = np.linalg.norm(closest_point(tri, np.repeat(p[None], len(tri), 0)) - p, axis=1)
        assert mesh_distance(Mesh(tri), p) == pytest.approx(float(ref.min()), abs=1e-12)


def _random_cov(rng: np.random.Generator, scales: F64) -> F64:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    out: F64 = (q * scales**2) @ q.T
    return out


def test_the_projection_in_a_fits_metric_is_the_nearest_point() -> None:
    """``closest_in_metric`` against scipy's SLSQP on each triangle's barycentric
    coordinates (the quadratic program itself): the same least distance, the point on its
    triangle."""
    from scipy.optimize import minimize

    tm = trimesh.load(str(FOREARM), force="mesh")
    tri = np.asarray(tm.vertices)[np.asarray(tm.faces)][:400]
    rng = np.random.default_rng(3)
    for scales in ([0.002, 0.01, 0.3], [0.01, 0.01, 0.01], [1e-4, 0.005, 2.0]):
        cov = _random_cov(rng, np.array(scales))
        p = tri.reshape(-1, 3).mean(0) + rng.normal(0, 0.03, 3)
        pts, d2 = closest_in_metric(tri, p, cov)
        inv = np.linalg.inv(cov)
        picks = np.concatenate((np.argsort(d2)[:10], rng.choice(len(tri), 10, replace=False)))
        for k in picks:
            a, b, c = tri[k]
            e = np.stack((b - a, c - a), 1)  # (3, 2)

            def f(st: F64, a: F64 = a, e: F64 = e, p: F64 = p, inv: F64 = inv) -> float:
                x = a + e @ st - p
                return float(x @ inv @ x)

            best = min(
                minimize(
                    f,
                    x0,
                    method="SLSQP",
                    bounds=[(0, 1), (0, 1)],
                    constraints=[{"type": "ineq", "fun": lambda st: 1 - st[0] - st[1]}],
                    options={"ftol": 1e-16, "maxiter": 500},
                ).fun
                for x0 in (np.array([1 / 3, 1 / 3]), np.array([0.05, 0.05]), np.array([0.9, 0.05]))
            )
            assert d2[k] <= best * (1 + 1e-6) + 1e-12
            assert d2[k] == pytest.approx(best, rel=1e-4, abs=1e-10)
            n = np.cross(b - a, c - a)
            assert abs(float((pts[k] - a) @ n)) / np.linalg.norm(n) < 1e-9


def test_a_line_that_never_turns_finds_each_entry_into_a_link() -> None:
    """A fit that is a line (long along the force) through a box finds where it enters the
    box, pushing in; a line that would pull out of every face it meets finds nothing."""
    g = Geometry("box", Pose(), (0.1, 0.1, 0.1))
    mesh = tessellate(g)
    assert mesh is not None
    d = np.array([0.0, 0.0, -1.0])  # pushing down, into the top face
    cov = 1e-8 * np.eye(3) + 4.0 * np.outer(d, d)
    hyps = surface_hypotheses(mesh, np.array([0.01, 0.02, 0.5]), cov, d, EvidenceSettings(), 1e-3)
    assert len(hyps) == 1
    p, c, d2, cos_in, normal = hyps[0]
    assert np.allclose(p, [0.01, 0.02, 0.05], atol=2e-3)
    assert d2 == pytest.approx(0.45**2 / 4, rel=1e-3)  # only the prior along the line
    assert cos_in == pytest.approx(1.0) and np.allclose(normal, [0, 0, 1])
    assert math.sqrt(max(np.linalg.eigvalsh(c))) < 2e-3  # the surface pins it along the line
    off = surface_hypotheses(mesh, np.array([0.3, 0.3, 0.5]), cov, d, EvidenceSettings(), 1e-3)
    assert all(h[2] > 100 for h in off)  # the line misses the box: no consistent entry


def test_plane_update_is_the_conditional_gaussian() -> None:
    """The surface as a measurement of the normal coordinate, against the joint Gaussian's
    conditional by sampling."""
    rng = np.random.default_rng(4)
    cov = _random_cov(rng, np.array([0.001, 0.004, 0.02]))
    p = np.array([0.01, -0.02, 0.03])
    n = np.array([0.0, 0.6, 0.8])
    ps, sg = np.zeros(3), 0.002
    p1, c1 = plane_update(p, cov, ps, n, sg)
    x = rng.multivariate_normal(p, cov, 400_000)
    w = np.exp(-0.5 * ((x - ps) @ n / sg) ** 2)
    mean = (w[:, None] * x).sum(0) / w.sum()
    var = (w[:, None, None] * np.einsum("ki,kj->kij", x - mean, x - mean)).sum(0) / w.sum()
    assert np.allclose(p1, mean, atol=3e-4)
    assert np.allclose(c1, var, atol=3e-6)


def test_radius95_holds_95_percent() -> None:
    """One Gaussian: the radius is the χ distribution's 95 % point in 3-D for an isotropic
    one; two far apart with 10 % on the far one: the radius reaches it."""
    r = radius95(np.zeros((1, 3)), (1e-6 * np.eye(3))[None], np.ones(1), np.zeros(3))
    assert r == pytest.approx(2.7955e-3, rel=0.03)
    far = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    r2 = radius95(far, np.stack([1e-6 * np.eye(3)] * 2), np.array([0.9, 0.1]), np.zeros(3))
    assert 0.097 < r2 < 0.104
    r3 = radius95(far, np.stack([1e-6 * np.eye(3)] * 2), np.array([0.97, 0.03]), np.zeros(3))
    assert r3 < 0.004


def test_a_collada_mesh_reads_as_written(tmp_path: Path) -> None:
    """A .dae written by trimesh's own COLLADA exporter (pycollada) reads back as the same
    triangles, scaled and placed as the URDF says."""
    from ftlog.contact.surface import load_mesh

    tm = trimesh.load(str(FOREARM), force="mesh")
    path = tmp_path / "forearm.dae"
    path.write_bytes(trimesh.exchange.dae.export_collada(tm))
    pose = _pose()
    g = Geometry("mesh", pose, (1.0, 2.0, 0.5), mesh=str(path))
    mesh = load_mesh(path, g)
    assert mesh is not None and len(mesh.tri) == len(tm.faces)
    ref = (np.asarray(tm.vertices) * [1.0, 2.0, 0.5]) @ pose.rotation.T + pose.translation
    assert np.allclose(
        np.sort(mesh.tri.reshape(-1, 3), axis=0),
        np.sort(ref[tm.faces].reshape(-1, 3), axis=0),
        atol=1e-6,
    )


def test_a_bad_mesh_is_left_out(tmp_path: Path) -> None:
    from ftlog.contact.surface import load_mesh

    bad = tmp_path / "x.stl"
    bad.write_bytes(b"solid x\nnot a facet\n")
    g = Geometry("mesh", Pose(), (1.0, 1.0, 1.0), mesh=str(bad))
    assert load_mesh(bad, g) is None or len(load_mesh(bad, g).tri) == 0  # type: ignore[union-attr]
    assert load_mesh(tmp_path / "missing.stl", g) is None
