"""How far a point is from a link's body: its collision shapes, else its skeleton.

Collision boxes, cylinders and spheres are used as solids (distance 0 inside). A link with
no usable collision shape (meshes are never opened) is represented by its skeleton: the
segments from its origin to the origin of each child joint, or to its centre of mass when it
has no child.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.urdf import Geometry, Urdf

F64 = NDArray[np.float64]


def _segment_distance(p: F64, a: F64, b: F64) -> float:
    """Distance from ``p`` to the segment ``a``–``b`` (3,), in plain floats: the sums numpy's
    ``@`` and ``norm`` make of 3-vectors (the same to the bit on every call of the fixtures
    and the variety sessions), in 2 instead of 13 µs a call."""
    (p0, p1, p2), (a0, a1, a2), (b0, b1, b2) = p.tolist(), a.tolist(), b.tolist()
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    den = d0 * d0 + d1 * d1 + d2 * d2
    t = (
        0.0
        if den < 1e-18
        else min(max(((p0 - a0) * d0 + (p1 - a1) * d1 + (p2 - a2) * d2) / den, 0.0), 1.0)
    )
    x0, x1, x2 = p0 - (a0 + t * d0), p1 - (a1 + t * d1), p2 - (a2 + t * d2)
    return math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


def _shape_distance(p_link: F64, g: Geometry) -> float:
    r, t = g.link_T_geom.rotation, g.link_T_geom.translation
    x = r.T @ (p_link - t)
    if g.kind == "sphere":
        return max(0.0, float(np.linalg.norm(x)) - g.size[0])
    if g.kind == "box":
        half = np.asarray(g.size) / 2
        return float(np.linalg.norm(np.maximum(np.abs(x) - half, 0.0)))
    if g.kind == "cylinder":
        rad, length = g.size
        radial = max(0.0, float(np.hypot(x[0], x[1])) - rad)
        axial = max(0.0, abs(float(x[2])) - length / 2)
        return float(np.hypot(radial, axial))
    raise ValueError(g.kind)


def skeleton(urdf: Urdf, link: str) -> list[tuple[F64, F64]]:
    """Segments (a, b), link frame, that stand for a link without collision shapes (made
    once per description and link: read-only)."""
    return urdf.memo(("skeleton", link), lambda: _skeleton(urdf, link))


def _skeleton(urdf: Urdf, link: str) -> list[tuple[F64, F64]]:
    origin = np.zeros(3)
    kids = [urdf.joints[j].parent_T_joint.translation for j in urdf.child_joints.get(link, [])]
    ends = [k for k in kids if np.linalg.norm(k) > 1e-6]
    if not ends:
        inertial = urdf.links[link].inertial
        ends = [inertial.com] if inertial is not None else [origin]
    return [(origin, e) for e in ends]


def distance_to_link(urdf: Urdf, link: str, p_link: F64) -> tuple[float, str]:
    """Distance (m) from ``p_link`` (link frame) to the link, and what it was measured to
    (``collision`` or ``skeleton``)."""
    shapes = urdf.memo(
        ("primitives", link), lambda: [g for g in urdf.links[link].collisions if g.kind != "mesh"]
    )
    if shapes:
        return min(_shape_distance(p_link, g) for g in shapes), "collision"
    return min(_segment_distance(p_link, a, b) for a, b in skeleton(urdf, link)), "skeleton"
