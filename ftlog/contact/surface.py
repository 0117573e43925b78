"""Where a line of action enters the robot's surface (Salisbury 1984; Bicchi et al. 1993).

A single wrench gives the contact's line of action but not where along it the contact is;
the body's surface does: the obstacle pushes into the body, so the contact is where the
line, followed along the force, first enters the body. This is what localizes a push whose
direction never turns (its lines of action are parallel and meet nowhere).

Shapes are the link's collision primitives — box, cylinder, sphere — (its visual ones when
it has no collision shape); meshes are not used here. Each intersection is solved in the
shape's own frame: a sphere and the side of a cylinder by the quadratic, a box and a
cylinder's caps by slabs.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import Geometry, Urdf

F64 = NDArray[np.float64]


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


def shapes(urdf: Urdf, link: str) -> list[Geometry]:
    """The link's primitive shapes: collision ones, else visual ones."""
    ln = urdf.links[link]
    prim = [g for g in ln.collisions if g.kind != "mesh"]
    return prim or [g for g in ln.visuals if g.kind != "mesh"]


def first_entry(urdf: Urdf, link: str, o: F64, d: F64) -> tuple[float, F64, float] | None:
    """The first of the link's shapes that the line ``o + λ d`` (link frame) enters along
    ``+d``: (λ, the point, the cosine between the force and the inward normal)."""
    best: tuple[float, F64, float] | None = None
    for g in shapes(urdf, link):
        hit = entry(g, o, d)
        if hit is None:
            continue
        lam, n = hit
        if best is None or lam < best[0]:
            best = (lam, o + lam * d, float(-(d @ n)))
    return best
