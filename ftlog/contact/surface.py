"""Where a line of action enters the robot's surface (Salisbury 1984; Bicchi et al. 1993).

A single wrench gives the contact's line of action but not where along it the contact is;
the body's surface does: the obstacle pushes into the body, so the contact is where the
line, followed along the force, first enters the body. This is what localizes a push whose
direction never turns (its lines of action are parallel and meet nowhere).

Shapes are the link's collision shapes (its visual ones when it has none): boxes, cylinders
and spheres as triangles (a cylinder in ``SECTIONS`` sections, a sphere as an icosphere:
each within 0.12 % of its radius; made here, so a robot of primitives never imports
trimesh and its 0.6 s of scipy), and meshes (STL, OBJ, DAE) when their files are found
(``package://`` through the package paths), loaded with trimesh within bounds
(``MAX_MESH_BYTES``, ``MAX_FACES``). Every shape is then triangles in its link's frame,
intersected (Möller–Trumbore) and projected onto (Ericson's closest point; in the fit's own
metric, :func:`closest_in_metric`) all triangles at once. A mesh that cannot be had is left
out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.resources import resolve_uri
from ftlog.dynamics.urdf import Geometry, Urdf

__all__ = [
    "ICO_SUBDIVISIONS",
    "MAX_FACES",
    "MAX_MESH_BYTES",
    "SECTIONS",
    "Mesh",
    "Surfaces",
    "closest_in_metric",
    "closest_points",
    "load_mesh",
    "mesh_distance",
    "mesh_entry",
    "normals",
    "tessellate",
]

F64 = NDArray[np.float64]
MAX_MESH_BYTES = 64 << 20
MAX_FACES = 2_000_000
SECTIONS = 64
ICO_SUBDIVISIONS = 4


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in its link's frame: ``tri`` (T, 3, 3) vertices of each face, and
    each face's bounding sphere (``centre`` (T, 3), ``radius`` (T,)) to cull with."""

    tri: F64
    centre: F64 = field(init=False, repr=False)
    radius: F64 = field(init=False, repr=False)
    normal: F64 = field(init=False, repr=False)  # (T, 3) outward unit normals

    def __post_init__(self) -> None:
        c = self.tri.mean(axis=1)
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "radius", np.linalg.norm(self.tri - c[:, None], axis=2).max(1))
        object.__setattr__(self, "normal", normals(self.tri))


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


def mesh_entry(
    mesh: Mesh, o: F64, d: F64, exits: bool = False, reach: float | None = None
) -> tuple[float, F64] | None:
    """Where ``o + λ d`` (λ ≥ 0) first crosses the mesh into it going along ``+d`` (a face
    whose outward normal faces the line): (λ, that normal); None when it misses. With
    ``exits``, the first crossing of any face, into the mesh or out of it (the normal then
    says which). With ``reach``, only crossings within that λ of a unit ``d`` (faces
    farther are culled by their bounding spheres)."""
    tri = mesh.tri
    if reach is not None:
        tri = tri[np.linalg.norm(mesh.centre - o, axis=1) - mesh.radius <= reach]
        if not len(tri):
            return None
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    n = np.cross(e1, e2)
    facing = np.einsum("ij,j->i", n, d) < 0  # entering: against the face's outward normal
    ok = (np.abs(det) > 1e-15) & (facing | exits)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - a
    u = np.einsum("ij,ij->i", s, p) * inv
    qv = np.cross(s, e1)
    v = (qv @ d) * inv
    lam = np.einsum("ij,ij->i", e2, qv) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (lam >= 0)
    if not hit.any():
        return None
    k = np.flatnonzero(hit)[np.argmin(lam[hit])]
    return float(lam[k]), n[k] / np.linalg.norm(n[k])


def closest_points(tri: F64, p: F64) -> F64:
    """The nearest point to ``p`` (3,) of every triangle ``tri`` (T, 3, 3): shape (T, 3)
    (Ericson's regions of a triangle, all triangles at once)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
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
    )  # (4, T, 3)
    inside = (va >= 0) & (vb >= 0) & (vc >= 0)
    dist = np.linalg.norm(cands - p, axis=2)
    dist[0, ~inside] = np.inf
    pick = np.argmin(dist, axis=0)
    out: F64 = cands[pick, np.arange(len(tri))]
    return out


def mesh_distance(mesh: Mesh, p: F64) -> float:
    """Distance from ``p`` (3,) to the mesh's surface: exactly, on the faces whose bounding
    sphere comes nearer than the nearest face centre's farthest corner (no other face can
    hold the nearest point)."""
    gap = np.linalg.norm(mesh.centre - p, axis=1)
    bound = float((gap + mesh.radius).min())  # some face lies wholly within this
    near = gap - mesh.radius <= bound
    return float(np.linalg.norm(closest_points(mesh.tri[near], p) - p, axis=1).min())


def closest_in_metric(tri: F64, p: F64, cov: F64) -> tuple[F64, F64]:
    """The nearest point to ``p`` (3,) of every triangle (T, 3, 3) in the Mahalanobis
    metric of ``cov`` (3, 3): the triangles are whitened (``cov^{-1/2}``, a linear map keeps
    them triangles), projected on Euclidean-ly, and mapped back.

    Returns
    -------
    points : ndarray, shape (T, 3)
        The nearest point of each triangle, in the triangles' frame.
    d2 : ndarray, shape (T,)
        Its squared Mahalanobis distance from ``p``.
    """
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    lam = np.maximum(lam, lam[-1] * 1e-14 + 1e-30)
    white = (vec / np.sqrt(lam)) @ vec.T  # cov^{-1/2}
    unwhite = (vec * np.sqrt(lam)) @ vec.T
    y = (tri - p) @ white.T
    near = closest_points(y, np.zeros(3))
    d2 = np.sum(near * near, axis=1)
    out: F64 = p + near @ unwhite.T
    return out, d2


def _outward(tri: F64) -> F64:
    """Triangles of a convex shape about its origin, each wound so its normal points out."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = np.einsum("ij,ij->i", n, tri.mean(axis=1)) < 0
    out: F64 = np.where(inward[:, None, None], tri[:, ::-1], tri)
    return out


def _box(size: tuple[float, ...]) -> F64:
    half = np.asarray(size, dtype=float) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    out: F64 = corners[np.array(faces)]
    return out


def _cylinder(radius: float, length: float) -> F64:
    a = np.linspace(0.0, 2 * np.pi, SECTIONS, endpoint=False)
    ring = np.stack((radius * np.cos(a), radius * np.sin(a)), 1)
    lo = np.column_stack((ring, np.full(SECTIONS, -length / 2)))
    hi = np.column_stack((ring, np.full(SECTIONS, length / 2)))
    nxt = np.roll(np.arange(SECTIONS), -1)
    side1 = np.stack((lo, lo[nxt], hi[nxt]), 1)
    side2 = np.stack((lo, hi[nxt], hi), 1)
    c_lo = np.broadcast_to([0.0, 0.0, -length / 2], (SECTIONS, 3))
    c_hi = np.broadcast_to([0.0, 0.0, length / 2], (SECTIONS, 3))
    caps = [np.stack((c_lo, lo[nxt], lo), 1), np.stack((c_hi, hi, hi[nxt]), 1)]
    return np.concatenate([side1, side2, *caps])


def _sphere(radius: float) -> F64:
    """An icosphere: the icosahedron's faces split ``ICO_SUBDIVISIONS`` times, every vertex
    pushed out onto the sphere."""
    t = (1 + 5**0.5) / 2
    v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=float,
    )  # fmt: skip
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    )  # fmt: skip
    tri = v[f]
    for _ in range(ICO_SUBDIVISIONS):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate(
            [np.stack(x, 1) for x in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
        )
    out: F64 = radius * tri / np.linalg.norm(tri, axis=2, keepdims=True)
    return out


def tessellate(g: Geometry) -> Mesh | None:
    """A box, cylinder (along its z) or sphere as triangles, placed in the link frame."""
    if g.kind == "box":
        tri = _box(g.size)
    elif g.kind == "cylinder":
        tri = _cylinder(g.size[0], g.size[1])
    elif g.kind == "sphere":
        tri = _sphere(g.size[0])
    else:
        return None
    r, t = g.link_T_geom.rotation, g.link_T_geom.translation
    return Mesh(_outward(tri) @ r.T + t)


def normals(tri: F64) -> F64:
    """Outward unit normals (T, 3) of triangles (T, 3, 3) wound counter-clockwise."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    out: F64 = n / np.where(ln > 0, ln, 1.0)
    return out


class Surfaces:
    """Every link's shapes as triangles (primitives tessellated, meshes read once, on first
    use)."""

    def __init__(
        self, urdf: Urdf, package_paths: Sequence[Path] = (), base: Path | None = None
    ) -> None:
        self.urdf, self.paths, self.base = urdf, list(package_paths), base
        self._meshes: dict[tuple[str, int], Mesh | None] = {}
        self._all: dict[str, Mesh | None] = {}

    def surface(self, link: str) -> Mesh | None:
        """All of the link's shapes as one mesh, link frame; None when it has none that can
        be had."""
        if link not in self._all:
            parts = [
                m.tri
                for m in (g if isinstance(g, Mesh) else tessellate(g) for g in self.shapes(link))
                if m is not None
            ]
            self._all[link] = Mesh(np.concatenate(parts)) if parts else None
        return self._all[link]

    def distance(self, link: str, p: F64) -> float | None:
        """Distance from ``p`` (link frame) to the link's mesh surfaces; None when the link
        has no mesh that could be read."""
        meshes = [m for m in self.shapes(link) if isinstance(m, Mesh)]
        if not meshes:
            return None
        return min(mesh_distance(m, p) for m in meshes)

    def meshed(self, link: str) -> bool:
        """Whether the link has a mesh that could be read."""
        return any(isinstance(m, Mesh) for m in self.shapes(link))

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
