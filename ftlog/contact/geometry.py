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

__all__ = ["distance_to_link", "skeleton"]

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
    """Distance from ``p_link`` (3,) to a box, sphere or cylinder (0 inside), in plain floats
    as :func:`_segment_distance` (``rᵀ (p − t)`` and the lengths as numpy sums them: the same
    on all 551 calls of the fixtures and the variety sessions)."""
    (p0, p1, p2), (t0, t1, t2) = p_link.tolist(), g.link_T_geom.translation.tolist()
    d0, d1, d2 = p0 - t0, p1 - t1, p2 - t2
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = g.link_T_geom.rotation.tolist()
    x0 = r00 * d0 + r10 * d1 + r20 * d2
    x1 = r01 * d0 + r11 * d1 + r21 * d2
    x2 = r02 * d0 + r12 * d1 + r22 * d2
    if g.kind == "sphere":
        return max(0.0, math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) - g.size[0])
    if g.kind == "box":
        h0, h1, h2 = (float(s) / 2 for s in g.size)
        e0, e1, e2 = max(abs(x0) - h0, 0.0), max(abs(x1) - h1, 0.0), max(abs(x2) - h2, 0.0)
        return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if g.kind == "cylinder":
        rad, length = g.size
        radial = max(0.0, math.hypot(x0, x1) - rad)
        axial = max(0.0, abs(x2) - length / 2)
        return math.hypot(radial, axial)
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
