"""Where a line of action enters the robot's surface (Salisbury 1984; Bicchi et al. 1993).

A single wrench gives the contact's line of action but not where along it the contact is;
the body's surface does: the obstacle pushes into the body, so the contact is where the
line, followed along the force, first enters the body. This is what localizes a push whose
direction never turns (its lines of action are parallel and meet nowhere).

Shapes are the link's collision shapes (its visual ones when it has none): boxes, cylinders
and spheres, each intersection solved in the shape's own frame (a sphere and the side of a
cylinder by the quadratic, a box and a cylinder's caps by slabs), and meshes (STL, OBJ, DAE)
when their files are found (``package://`` through the package paths), loaded with trimesh
within bounds (``MAX_MESH_BYTES``, ``MAX_FACES``) and intersected triangle by triangle
(Möller–Trumbore, all triangles at once). A mesh that cannot be had is left out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.resources import resolve_uri
from ftlog.dynamics.urdf import Geometry, Urdf

F64 = NDArray[np.float64]
MAX_MESH_BYTES = 64 << 20
MAX_FACES = 2_000_000


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in its link's frame: ``tri`` (T, 3, 3) vertices of each face."""

    tri: F64


def load_mesh(path: Path, g: Geometry) -> Mesh | None:
    """The mesh file ``path`` scaled and placed as ``g`` says; None when it cannot be read
    (missing, too large, not a mesh trimesh reads)."""
    try:
        if path.stat().st_size > MAX_MESH_BYTES:
            return None
        import trimesh

        m = trimesh.load(str(path), force="mesh", process=False)
    except Exception:  # an unreadable or hostile file is a mesh left out, never an error
        return None
    faces = np.asarray(getattr(m, "faces", np.zeros((0, 3))), dtype=np.int64)
    verts = np.asarray(getattr(m, "vertices", np.zeros((0, 3))), dtype=float)
    if not len(faces) or len(faces) > MAX_FACES or not np.isfinite(verts).all():
        return None
    verts = verts * np.asarray(g.size, dtype=float)[None]
    r, t = g.link_T_geom.rotation, g.link_T_geom.translation
    return Mesh((verts @ r.T + t)[faces])


def mesh_entry(mesh: Mesh, o: F64, d: F64) -> tuple[float, F64] | None:
    """Where ``o + λ d`` first crosses the mesh into it going along ``+d`` (a face whose
    outward normal faces the line): (λ, that normal); None when it misses."""
    a, b, c = mesh.tri[:, 0], mesh.tri[:, 1], mesh.tri[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    n = np.cross(e1, e2)
    facing = np.einsum("ij,j->i", n, d) < 0  # entering: against the face's outward normal
    ok = (np.abs(det) > 1e-15) & facing
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - a
    u = np.einsum("ij,ij->i", s, p) * inv
    qv = np.cross(s, e1)
    v = (qv @ d) * inv
    lam = np.einsum("ij,ij->i", e2, qv) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1)
    if not hit.any():
        return None
    k = np.flatnonzero(hit)[np.argmin(lam[hit])]
    return float(lam[k]), n[k] / np.linalg.norm(n[k])


def mesh_distance(mesh: Mesh, p: F64) -> float:
    """Distance from ``p`` (3,) to the mesh's surface: the nearest point of every triangle
    (Ericson's regions of a triangle, all triangles at once), the least of them."""
    a, b, c = mesh.tri[:, 0], mesh.tri[:, 1], mesh.tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    den = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(den != 0, vb / den, 0.0)
        w = np.where(den != 0, vc / den, 0.0)
        q = a + ab * v[:, None] + ac * w[:, None]  # inside the face
        # edges and vertices where the projection falls outside
        t_ab = np.clip(d1 / np.where(d1 - d3 != 0, d1 - d3, 1.0), 0, 1)
        t_ac = np.clip(d2 / np.where(d2 - d6 != 0, d2 - d6, 1.0), 0, 1)
        t_bc = np.clip(
            (d4 - d3) / np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) + (d5 - d6), 1.0), 0, 1
        )
    cands = np.stack(
        [
            q,
            a + ab * t_ab[:, None],
            a + ac * t_ac[:, None],
            b + (c - b) * t_bc[:, None],
        ]
    )
    inside = (va >= 0) & (vb >= 0) & (vc >= 0)
    dist = np.linalg.norm(cands - p, axis=2)
    dist[0, ~inside] = np.inf
    return float(dist.min())


class Surfaces:
    """Every link's shapes for :func:`first_entry`: primitives, and meshes once loaded
    (each file read once, on first use)."""

    def __init__(
        self, urdf: Urdf, package_paths: Sequence[Path] = (), base: Path | None = None
    ) -> None:
        self.urdf, self.paths, self.base = urdf, list(package_paths), base
        self._meshes: dict[tuple[str, int], Mesh | None] = {}

    def distance(self, link: str, p: F64) -> float | None:
        """Distance from ``p`` (link frame) to the link's mesh surfaces; None when the link
        has no mesh that could be read."""
        meshes = [m for m in self.shapes(link) if isinstance(m, Mesh)]
        if not meshes:
            return None
        return min(mesh_distance(m, p) for m in meshes)

    def shapes(self, link: str) -> list[Geometry | Mesh]:
        ln = self.urdf.links[link]
        geoms = list(ln.collisions) or list(ln.visuals)
        out: list[Geometry | Mesh] = []
        for i, g in enumerate(geoms):
            if g.kind != "mesh":
                out.append(g)
                continue
            key = (link, i)
            if key not in self._meshes:
                path = resolve_uri(g.mesh, self.paths, self.base)
                self._meshes[key] = None if path is None else load_mesh(path, g)
            mesh = self._meshes[key]
            if mesh is not None:
                out.append(mesh)
        return out


def _slab(x0: float, u: float, lo: float, hi: float) -> tuple[float, float]:
    if abs(u) < 1e-12:
        return (-math.inf, math.inf) if lo <= x0 <= hi else (math.inf, -math.inf)
    a, b = (lo - x0) / u, (hi - x0) / u
    return (a, b) if a <= b else (b, a)


def entry(g: Geometry, o: F64, d: F64) -> tuple[float, F64] | None:
    """Where the line ``o + λ d`` (link frame, ``d`` unit) enters shape ``g`` going along
    ``+d``: (λ, the outward normal there, link frame); None when it misses."""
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


def first_entry(surfaces: Surfaces, link: str, o: F64, d: F64) -> tuple[float, F64, float] | None:
    """The first of the link's shapes that the line ``o + λ d`` (link frame) enters along
    ``+d``: (λ, the point, the cosine between the force and the inward normal)."""
    best: tuple[float, F64, float] | None = None
    for g in surfaces.shapes(link):
        hit = mesh_entry(g, o, d) if isinstance(g, Mesh) else entry(g, o, d)
        if hit is None:
            continue
        lam, n = hit
        if best is None or lam < best[0]:
            best = (lam, o + lam * d, float(-(d @ n)))
    return best
