"""Which link, where on its surface, and how sure: the hypotheses of one contact weighed.

Every candidate body has a least-squares point of the contact's lines of action with its
covariance (:func:`ftlog.contact.localize.fit_points_full`). A hypothesis is a link of that
body and a point of the link's surface: the point of the surface nearest to the fit in the
fit's own (Mahalanobis) metric, among the faces the force pushes into (Salisbury 1984;
Bicchi et al. 1993). A push whose direction never turns has a fit that is a line, not a
point; the same projection then finds where that line enters the surface — every such entry
is a hypothesis of its own.

Each hypothesis is scored by ``-2 log`` of its evidence, relative to the best:

- how much worse the body's lines meet than the best body's (Δχ², in units of the best
  fit's own residual variance and the frames' correlation);
- how far the fit is from the surface point (its squared Mahalanobis distance, with the
  shapes' own tolerance (``surface_sigma_m`` for meshes, ``primitive_sigma_m`` for
  boxes, cylinders and spheres), under Student's t: the covariance is itself
  estimated);
- an incidence beyond the friction cone (force more than ``cone_deg`` from the inward
  normal) as a soft penalty;
- too little room in front of the point for an obstacle: its outward normal meets the
  robot again within ``obstacle_m``.

Shares are the normalized evidences. The point of a hypothesis is the fit updated by its
surface (the tangent plane as a measurement of the normal coordinate), and ``r95_m`` is the
radius about the chosen point that holds 95 % of the mixture of all hypotheses — a runner-up
with a share of a few percent puts its distance into the radius, so a link ambiguity shows.
Links without any surface (no shapes, meshes not found) stand for themselves by their
skeleton distance. A link's shapes are a model of its surface, not the surface: each link
with shapes also has an off-surface hypothesis (the fit itself, at a prior cost of
``off_primitive_penalty``, or ``off_mesh_penalty`` for a link with meshes), which wins when
the lines meet well away from every shape, as they do where the collision shapes are
coarse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.surface import Mesh, closest_in_metric, closest_points
from ftlog.rows import row_norms

__all__ = [
    "NORMAL_REACH_M",
    "TIE_M",
    "EvidenceSettings",
    "Hypothesis",
    "distance_penalty",
    "incidence_penalty",
    "plane_update",
    "radius95",
    "room_penalty",
    "surface_hypotheses",
    "weigh",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class EvidenceSettings:
    """How hypotheses are weighed (lengths in m, angles in degrees)."""

    surface_sigma_m: float = 0.0015  # how well a link's meshes stand for its real surface
    primitive_sigma_m: float = 0.01  # how well boxes, cylinders and spheres do
    skeleton_sigma_m: float = 0.03  # a link known only by its skeleton: about its thickness
    cone_deg: float = 45.0  # friction cone half-angle (μ = 1) within which incidence is free
    cone_soft_deg: float = 10.0  # the penalty's scale beyond the cone
    max_per_link: int = 4  # distinct surface points (entries) per link
    separation_m: float = 0.005  # closer surface points are one hypothesis
    spread_d2: float = 25.0  # hypotheses up to this much worse than a link's best are kept
    consistent_d2: float = 16.0  # a fit farther than 4σ from every surface: none consistent
    dof: float = 5.0  # the covariance's own degrees of freedom (a six-block jackknife's)
    # -2 log prior that the contact is off the link's modelled surface: boxes, cylinders
    # and spheres are coarse stand-ins (1 %), meshes follow the real surface (0.01 %)
    off_primitive_penalty: float = 9.21
    off_mesh_penalty: float = 18.42
    obstacle_m: float = 0.05  # an obstacle is about this thick: it needs that much room


@dataclass
class Hypothesis:
    """One link and point for a contact.

    Attributes
    ----------
    link : str
    body : int
    p_link : ndarray, shape (3,)
        The point, link frame, m.
    cov_link : ndarray, shape (3, 3)
        Its covariance, link frame, m².
    score : float
        ``-2 log`` evidence (lower is better), not yet relative.
    d2 : float
        Squared Mahalanobis distance of the fit from the surface point (0 for a skeleton
        link on its skeleton).
    incidence_cos : float
        Cosine between the mean force and the inward normal (NaN without a surface).
    on_surface : bool
        Whether the point comes from the link's surface.
    normal_link : ndarray, shape (3,), or None
        The outward normal there (surface hypotheses).
    share : float
        Normalized evidence among all of the contact's hypotheses.
    """

    link: str
    body: int
    p_link: F64
    cov_link: F64
    score: float
    d2: float
    incidence_cos: float
    on_surface: bool
    share: float = 0.0
    normal_link: F64 | None = None  # the outward normal at the point, link frame


def plane_update(p: F64, cov: F64, ps: F64, n: F64, sigma: float) -> tuple[F64, F64]:
    """The fit ``p`` (3,), covariance ``cov`` (3, 3), updated by the measurement that the
    point lies on the plane through ``ps`` with unit normal ``n``, to within ``sigma`` (m):
    ``(p', cov')``, a Kalman update of the normal coordinate."""
    cn = cov @ n
    s = float(n @ cn) + sigma * sigma
    gain = cn / s
    p_new = p + gain * float(n @ (ps - p))
    cov_new = cov - np.outer(gain, cn)
    return p_new, 0.5 * (cov_new + cov_new.T)


#: surface points this close (m) are one: where faces meet
TIE_M = 1e-9


def surface_hypotheses(
    mesh: Mesh,
    p: F64,
    cov: F64,
    force_dir: F64,
    settings: EvidenceSettings,
    sigma_m: float,
    normal_reach_m: float = 0.0,
) -> list[tuple[F64, F64, float, float, F64]]:
    """Surface points for a fit on one link.

    Parameters
    ----------
    mesh : Mesh
        The link's surface (its triangles and their normals), link frame.
    p, cov : ndarray, shapes (3,) and (3, 3)
        The fit and its covariance, link frame.
    force_dir : ndarray, shape (3,)
        The mean force's unit direction, link frame: only faces it pushes into count.
    sigma_m : float
        How well the triangles stand for the real surface (m).
    normal_reach_m : float
        The incidence is taken with the most favourable normal of the faces within this of
        the point (:func:`_incidence`; a mesh's, whose edges are chance); 0: the point's own
        face (a box's, cylinder's or sphere's edges are the shape's).

    Returns
    -------
    list of (point, covariance, d2, incidence cosine, outward normal)
        The updated point and covariance, the fit's squared Mahalanobis distance from the
        surface point, the cosine of the force with the inward normal, and the outward unit
        normal there (link frame); best first, at most ``max_per_link``, at least
        ``separation_m`` apart.
    """
    facing = mesh.normal @ force_dir < 0.0  # the force pushes into this face
    if not facing.any():
        return []
    tri, nrm = mesh.tri[facing], mesh.normal[facing]
    slack = cov + sigma_m**2 * np.eye(3)
    pts, d2 = closest_in_metric(tri, p, slack)
    out: list[tuple[F64, F64, float, float, F64]] = []
    alive = np.ones(len(tri), bool)
    best = float(d2.min())
    while alive.any() and len(out) < settings.max_per_link:
        k = int(np.flatnonzero(alive)[np.argmin(d2[alive])])
        if d2[k] > best + settings.spread_d2:
            break
        ps = pts[k]
        near = np.linalg.norm(pts - ps, axis=1)
        # faces that meet at this point (it projects onto their shared edge or corner): their
        # mean normal, so that which of them is nearest by a rounding error does not matter
        tie = alive & (near <= TIE_M)
        n = nrm[tie].sum(axis=0)
        n = n / np.linalg.norm(n) if np.linalg.norm(n) > 0 else nrm[k]
        alive &= near > settings.separation_m
        p_new, cov_new = plane_update(p, cov, ps, n, sigma_m)
        if any(np.linalg.norm(p_new - o[0]) <= settings.separation_m for o in out):
            continue  # another face's update that lands on a point already found
        cos_in = float(-(n @ force_dir))
        if normal_reach_m > 0:
            cos_in = max(cos_in, _incidence(tri, nrm, ps, force_dir, normal_reach_m))
        out.append((p_new, cov_new, float(d2[k]), cos_in, n))
    return out


#: a mesh's faces within this of a surface point (three of its tolerance) may hold the
#: real surface's normal there
NORMAL_REACH_M = 0.0045


def _incidence(tri: F64, nrm: F64, ps: F64, force_dir: F64, reach: float) -> float:
    """The cosine of the force ``force_dir`` with the inward normal at the surface point
    ``ps``, taken with the most favourable normal of the faces ``tri`` (T, 3, 3), normals
    ``nrm``, within ``reach`` (m) of it (:data:`NORMAL_REACH_M`): a mesh stands for the
    real surface only to its tolerance, and near one of its edges the face a point falls on
    is chance (a coarse mesh's chamfer turns the normal by 45° within a millimetre: the
    incidence then taken from the wrong face put a true contact beyond the friction cone
    and its share at 5 %, the line's other entry on another link at 95 %)."""
    centre = tri.mean(axis=1)
    extent = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    cands = np.flatnonzero(np.linalg.norm(centre - ps, axis=1) <= reach + extent)
    gap = np.linalg.norm(closest_points(tri[cands], ps) - ps, axis=1)
    within = cands[gap <= reach]
    return float(np.max(-(nrm[within] @ force_dir))) if within.size else -1.0


def distance_penalty(d2: float, settings: EvidenceSettings) -> float:
    """``-2 log`` likelihood of a squared distance ``d2`` from the surface in units of a
    covariance that is itself estimated (Student's t with ``dof`` degrees of freedom): as
    ``d2`` near the fit, with heavier tails, so a far surface point keeps a share."""
    nu = settings.dof
    return (nu + 1.0) * math.log1p(d2 / nu)


def room_penalty(gap_m: float, settings: EvidenceSettings) -> float:
    """``-2 log`` prior of a surface point whose outward normal meets the robot again
    ``gap_m`` away: an obstacle pushing there has to fit in front of it, so a point facing
    another part of the robot closely is less likely than one facing free space."""
    if not gap_m < settings.obstacle_m:
        return 0.0
    return -2.0 * math.log(max(gap_m, 1e-4) / settings.obstacle_m)


def incidence_penalty(cos_in: float, settings: EvidenceSettings) -> float:
    """``-2 log`` prior of an incidence: free within the friction cone, quadratic beyond."""
    if not math.isfinite(cos_in):
        return 0.0
    theta = math.degrees(math.acos(max(-1.0, min(1.0, cos_in))))
    over = max(0.0, theta - settings.cone_deg) / settings.cone_soft_deg
    return over * over


def weigh(hyps: list[Hypothesis]) -> None:
    """Set each hypothesis' share from the scores (in place)."""
    if not hyps:
        return
    s = np.array([h.score for h in hyps])
    w = np.exp(-0.5 * (s - s.min()))
    w /= w.sum()
    for h, wi in zip(hyps, w, strict=True):
        h.share = float(wi)


_DRAWS = np.random.default_rng(20261214).standard_normal((4000, 3))


def radius95(points: F64, covs: F64, shares: F64, centre: F64, level: float = 0.95) -> float:
    """The radius about ``centre`` (3,) that holds ``level`` of a Gaussian mixture.

    Parameters
    ----------
    points, covs : ndarray, shapes (H, 3) and (H, 3, 3)
        The mixture's means and covariances, one frame (m, m²).
    shares : ndarray, shape (H,)
        Its weights (summing to 1).

    The mixture is sampled with fixed standard-normal draws (4000 per component, so the
    radius is reproducible), and the weighted quantile of the distances taken.
    """
    keep = np.asarray(shares) >= 1e-4
    c = np.asarray(covs)[keep]
    lam, vec = np.linalg.eigh(0.5 * (c + c.transpose(0, 2, 1)))
    root = vec * np.sqrt(np.maximum(lam, 0.0))[:, None, :]
    x = np.asarray(points)[keep][:, None, :] + _DRAWS[None] @ root.transpose(0, 2, 1)
    d = row_norms(x - centre).ravel()  # (H × draws,)
    wt = np.repeat(np.asarray(shares)[keep] / len(_DRAWS), len(_DRAWS))
    order = np.argsort(d)
    cum = np.cumsum(wt[order])
    k = int(np.searchsorted(cum, level * cum[-1]))
    return float(d[order][min(k, len(d) - 1)])
