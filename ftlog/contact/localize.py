"""Where a contact is: intersect the lines of action in each candidate link's frame.

Each frame k of a contact gives a line of action (Eq. 3): the points P (sensor frame) with
``P × F_k = M_k``. The contact point is fixed on a link, not in the sensor frame, so with
``P = R_k p + t_k`` (``sensor_T_link`` at frame k) every frame gives two independent linear
equations in the link-frame point ``p``::

    -[F_k]× R_k p = M_k - t_k × F_k

Stacked over the frames and solved by least squares, this weights each frame by what it
knows: the moment residual's noise (sensor moment noise plus lever arm times force noise) is
the same in every frame, while the constraint a frame puts on ``p`` grows with |F_k|. The
distance of line k from the point is its moment residual divided by |F_k|.

The link and the point are then weighed against the robot's surface
(:mod:`ftlog.contact.evidence`): every candidate body's fit (on a moving robot only the
true body — and bodies that did not move relative to it — make the lines meet) is projected
onto each of its links' surfaces in the fit's own metric, a push whose direction never
turns giving a line, whose entries into the surface are the hypotheses. The best
hypothesis is reported with its share of the evidence, the runner-up on another link, and
``r95_m``, the radius that holds 95 % of all hypotheses' probability. A contact with no
surface point consistent with its lines, or whose radius is over ``max_r95_m``, is reported
unlocalized instead of as a wrong point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.evidence import (
    EvidenceSettings,
    Hypothesis,
    distance_penalty,
    incidence_penalty,
    radius95,
    room_penalty,
    surface_hypotheses,
    weigh,
)
from ftlog.contact.geometry import distance_to_link
from ftlog.contact.surface import Surfaces, mesh_entry
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.rnea import link_poses
from ftlog.dynamics.urdf import Urdf

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class LocalizeSettings:
    """Options of the default (link-frame least-squares) method."""

    min_fraction: float = 0.3  # frames whose |F| is at least this fraction of the peak's
    max_frames: int = 600
    max_r95_m: float = 0.02  # a point less sure than this is reported unlocalized
    prior_m: float = 2.0  # the point is within about this of its body's origin
    evidence: EvidenceSettings = field(default_factory=EvidenceSettings)


@dataclass
class Candidate:
    """One body's fit."""

    link: str
    body: int
    p_body: F64
    residual_m: float
    cond: float
    sigma_m: float
    distance_m: float


@dataclass(frozen=True)
class RunnerUp:
    """The best hypothesis on another link than the chosen one."""

    link: str
    p_link: F64  # (3,), its link's frame, m
    p_sensor: F64  # (3,), sensor frame at the peak, m
    share: float  # its link's share of the evidence


@dataclass
class Localization:
    """The localization of one event.

    Attributes
    ----------
    link : str or None
        The link the contact is on (None when unlocalized).
    p_link : ndarray, shape (3,)
        Contact point in ``link``'s frame, m (NaN when unlocalized).
    p_sensor : ndarray, shape (3,)
        Contact point in the sensor frame at the peak frame, m (NaN when unlocalized).
    residual_m : float
        RMS distance of the lines of action from the point.
    cond : float
        Smallest over largest singular value of the line-direction matrix (≈ the angular
        spread of the lines, rad); near 0 for near-parallel lines.
    sigma_m : float
        Largest standard deviation of the chosen point (its covariance's largest axis).
    r95_m : float
        Radius about ``p_sensor`` that holds 95 % of the probability of all hypotheses (NaN
        when not computed: the paper's method).
    share : float
        The chosen link's share of the evidence (NaN when not computed).
    runner_up : RunnerUp or None
        The best hypothesis on another link.
    on_surface : bool
        Whether the point lies on the link's surface (its shapes or meshes).
    """

    link: str | None
    p_link: F64
    p_sensor: F64
    residual_m: float
    cond: float
    sigma_m: float
    n_frames: int
    localized: bool
    reason: str = ""
    candidates: list[Candidate] = field(default_factory=list)
    r95_m: float = float("nan")
    share: float = float("nan")
    runner_up: RunnerUp | None = None
    on_surface: bool = False
    hypotheses: list[Hypothesis] = field(default_factory=list)


def skew(v: F64) -> F64:
    """Cross-product matrices of vectors ``v`` of shape (K, 3): shape (K, 3, 3)."""
    z = np.zeros(len(v))
    return np.stack(
        [
            np.stack([z, -v[:, 2], v[:, 1]], 1),
            np.stack([v[:, 2], z, -v[:, 0]], 1),
            np.stack([-v[:, 1], v[:, 0], z], 1),
        ],
        1,
    )


def fit_point(
    force: F64,
    moment: F64,
    rot: F64,
    trans: F64,
    sigma_f: float,
    sigma_m: float,
    iterations: int = 3,
) -> tuple[F64, float, float, float]:
    """Generalized least-squares point fixed in a moving frame, from lines of action.

    With measurement noise δF (σ_f per axis) and δM (σ_m per axis), the residual
    ``M_k − P_k × F_k`` of frame k has covariance ``σ_m² I + σ_f² (|P_k|² I − P_k P_kᵀ)``:
    along ``P_k`` only the moment noise, across it also the force noise times the lever arm
    (at 0.7 m, 14× the moment noise of a typical sensor). The fit starts from ordinary least
    squares and re-weights each frame by that covariance (``iterations`` times).

    Parameters
    ----------
    force, moment : ndarray, shape (K, 3)
        External wrench per frame, sensor frame.
    rot, trans : ndarray, shapes (K, 3, 3) and (K, 3)
        ``sensor_T_frame`` per frame.
    sigma_f, sigma_m : float
        Noise per axis of the external force (N) and moment (N·m).

    Returns
    -------
    p : ndarray, shape (3,)
        The point in the moving frame.
    residual_m : float
        RMS distance of the lines of action from the point.
    cond : float
        Smallest over largest singular value of the stacked unit line-direction matrices.
    sigma_m : float
        Largest standard deviation of ``p`` (from the weighted fit's covariance).
    """
    p, resid, cond, sigma = fit_points(
        force, moment, rot[None], trans[None], sigma_f, sigma_m, iterations
    )
    return p[0], float(resid[0]), float(cond[0]), float(sigma[0])


def _solve3(ata: F64, atb: F64) -> F64:
    """Minimum-norm least-squares solutions of B symmetric 3×3 systems (B, 3, 3) @ x = (B, 3),
    as ``numpy.linalg.lstsq`` gives them, from one batched eigendecomposition."""
    lam, vec = np.linalg.eigh(ata)
    cut = lam[:, -1:] * (3 * np.finfo(np.float64).eps)
    inv = np.where(lam > np.maximum(cut, 0.0), 1.0 / np.where(lam > 0, lam, 1.0), 0.0)
    coef = np.einsum("bij,bi->bj", vec, atb) * inv  # Vᵀ b, scaled
    out: F64 = np.einsum("bij,bj->bi", vec, coef)
    return out


class Fit(NamedTuple):
    """:func:`fit_points_full`'s results for B candidate frames.

    Attributes
    ----------
    p : ndarray, shape (B, 3)
        The point in each frame, m.
    residual_m, cond, sigma_m : ndarray, shape (B,)
        As :func:`fit_point` gives them.
    cov : ndarray, shape (B, 3, 3)
        The point's covariance, m²: the weighted fit's, with a weak prior (``prior_m``
        about the frame's origin, so lines that never turn give a long but finite axis),
        scaled by the excess residual and by the frames' correlation (``vif``).
    chi2 : ndarray, shape (B,)
        Weighted residual sum of squares.

    dof : int
        Its degrees of freedom (two per frame, less three).
    vif : ndarray, shape (B,)
        Variance inflation from the residuals' lag-one correlation between frames,
        ``(1 + ρ) / (1 − ρ)``: correlated frames know less than their count says.
    """

    p: F64
    residual_m: F64
    cond: F64
    sigma_m: F64
    cov: F64
    chi2: F64
    dof: int
    vif: F64


def fit_points(
    force: F64,
    moment: F64,
    rot: F64,
    trans: F64,
    sigma_f: float,
    sigma_m: float,
    iterations: int = 3,
) -> tuple[F64, F64, F64, F64]:
    """:func:`fit_point` for B candidate frames at once (the same lines of action).

    Parameters
    ----------
    force, moment : ndarray, shape (K, 3)
    rot, trans : ndarray, shapes (B, K, 3, 3) and (B, K, 3)
        ``sensor_T_frame`` per candidate and frame.

    Returns
    -------
    p : ndarray, shape (B, 3)
    residual_m, cond, sigma_m : ndarray, shape (B,)
    """
    fit = fit_points_full(force, moment, rot, trans, sigma_f, sigma_m, iterations)
    return fit.p, fit.residual_m, fit.cond, fit.sigma_m


def fit_points_full(
    force: F64,
    moment: F64,
    rot: F64,
    trans: F64,
    sigma_f: float,
    sigma_m: float,
    iterations: int = 3,
    prior_m: float = 2.0,
    offset: tuple[float, float] | None = None,
    mask: NDArray[np.bool_] | None = None,
) -> Fit:
    """:func:`fit_points` with the covariance, χ² and frame correlation of each fit
    (:class:`Fit`); shapes as there. ``offset``: the σ per axis (N, N·m) of a wrench offset
    all frames share (the compensation's slow error, :func:`ftlog.detect.residual.
    offset_sigma`), whose effect on the point joins the covariance: near-parallel lines
    make it large along them, however many frames there are. ``mask`` (B, K): the frames
    each candidate uses (:func:`block_jackknife`'s)."""
    nb, k = rot.shape[0], len(force)
    fn = np.linalg.norm(force, axis=1)
    a = -skew(force)[None] @ rot  # (B, K, 3, 3); matmul: einsum here is 5× slower
    b = moment[None] - np.cross(trans, force[None])  # (B, K, 3)
    if mask is not None:  # (B, K): frames each candidate leaves out weigh nothing
        a = a * mask[:, :, None, None]
        b = b * mask[:, :, None]
    a_n = a / fn[None, :, None, None]
    b_n = b / fn[None, :, None]

    def normal(aa: F64, bb: F64) -> tuple[F64, F64]:
        a2 = aa.reshape(nb, 3 * k, 3)
        return a2.transpose(0, 2, 1) @ a2, (bb.reshape(nb, 1, 3 * k) @ a2)[:, 0]

    ata_n, atb = normal(a_n, b_n)
    mk = np.ones((nb, k)) if mask is None else mask.astype(np.float64)
    # the first pass weighs frame k by 1/|F_k|²: its noise term (see _eiv) is 2σ_f²/|F_k|² I
    w_n = mk * (2.0 / fn**2)[None, :]
    rot_t = rot.transpose(0, 1, 3, 2)
    rt = (rot_t @ trans[..., None])[..., 0]  # (B, K, 3): Rᵀt
    corr_n = sigma_f**2 * np.sum(w_n, axis=1)[:, None, None] * np.eye(3)[None]
    corr_bn = sigma_f**2 * (w_n[:, None, :] @ rt)[:, 0]
    ata_c, atb_c = _eiv(ata_n, atb, corr_n, corr_bn)
    try:
        p = _solve3(ata_c, atb_c)
    except np.linalg.LinAlgError:
        nan = np.full(nb, np.nan)
        return Fit(
            np.full((nb, 3), np.nan),
            np.full(nb, np.inf),
            np.zeros(nb),
            nan,
            np.full((nb, 3, 3), np.nan),
            nan,
            max(1, 2 * k - 3),
            np.ones(nb),
        )
    sm = max(sigma_m, 1e-9)
    aw, bw, ata = a_n, b_n, ata_n
    for _ in range(iterations):
        pk = np.einsum("bkij,bj->bki", rot, p) + trans
        n2 = np.sum(pk * pk, axis=2)
        u = pk / np.sqrt(np.maximum(n2, 1e-18))[..., None]
        w_par = 1.0 / sm
        w_perp = 1.0 / np.sqrt(sm**2 + sigma_f**2 * n2)
        # W = w_perp 1 + (w_par - w_perp) u uᵀ, applied without forming it
        gu = (w_par - w_perp)[..., None] * u
        aw = (
            w_perp[..., None, None] * a
            + gu[..., :, None] * np.einsum("bki,bkij->bkj", u, a)[..., None, :]
        )
        bw = w_perp[..., None] * b + gu * np.sum(u * b, axis=2, keepdims=True)
        ata, atb = normal(aw, bw)
        # the noise term of W = w_perp² 1 + (w_par² − w_perp²) u uᵀ: tr(W) 1 − W
        c_iso = mk * (w_perp**2 + w_par**2)
        c_u = mk * (w_par**2 - w_perp**2)
        v = (rot_t @ u[..., None])[..., 0]  # Rᵀu
        cv = c_u[..., None] * v
        corr = sigma_f**2 * (
            np.sum(c_iso, axis=1)[:, None, None] * np.eye(3)[None] - cv.transpose(0, 2, 1) @ v
        )
        ut = np.sum(u * trans, axis=2)  # (B, K)
        corr_b = sigma_f**2 * ((c_iso[:, None, :] @ rt)[:, 0] - (ut[:, None, :] @ cv)[:, 0])
        ata_c, atb_c = _eiv(ata, atb, corr, corr_b)
        try:
            p = _solve3(ata_c, atb_c)
        except np.linalg.LinAlgError:
            break
    r = np.einsum("bkij,bj->bki", a_n, p) - b_n
    resid = np.sqrt(np.sum(r**2, axis=(1, 2)) / k)
    ev = np.linalg.eigvalsh(ata_n)  # (B, 3), ascending
    cond = np.where(
        ev[:, -1] > 0,
        np.sqrt(np.maximum(ev[:, 0], 0.0) / np.where(ev[:, -1] > 0, ev[:, -1], 1.0)),
        0.0,
    )
    rw = np.einsum("bkij,bj->bki", aw, p) - bw
    dof = max(1, 2 * k - 3)
    chi2 = np.sum(rw**2, axis=(1, 2))
    scale = np.maximum(1.0, chi2 / dof)
    if k > 2:
        rho = np.sum(rw[:, 1:] * rw[:, :-1], axis=(1, 2)) / np.maximum(chi2, 1e-300)
    else:
        rho = np.zeros(nb)
    rho = np.clip(rho, 0.0, 0.98)
    vif = (1.0 + rho) / (1.0 - rho)
    # the information the lines hold beyond their forces' noise (the corrected normal
    # matrix): its inverse covers the errors at its stated level (95 % radii held 96 % of
    # 145 simulated contacts' errors, where the uncorrected fit's held 81 %)
    reg_inv = np.asarray(np.linalg.inv(ata_c + np.eye(3)[None] / prior_m**2), dtype=np.float64)
    cov = np.asarray(reg_inv * (scale * vif)[:, None, None], dtype=np.float64)
    if offset is not None:  # a wrench offset the frames share moves the point too
        cov = cov + _offset_cov(p, rot, trans, a, aw, reg_inv, sigma_f, sm, offset)
    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(cov).max(axis=1), 0.0))
    return Fit(p, resid, cond, sigma, cov, chi2, dof, vif)


def _eiv(ata: F64, atb: F64, corr: F64, corr_b: F64) -> tuple[F64, F64]:
    """The normal equations ``ata p = atb`` (B, 3, 3), (B, 3) corrected for the noise in
    the forces they are built from (errors in variables). The rows ``−[F_k]× R_k`` hold the
    force's noise e (σ_f per axis), and ``E[[e]×ᵀ W [e]×] = σ_f² (tr W · 1 − W)``: the
    normal matrix gains ``corr`` (Σ_k R_kᵀ(tr W_k 1 − W_k) R_k σ_f²) and the right side
    loses ``corr_b`` (the same with ``t_k``), which pulls the point towards the frame's
    origin along the directions the lines barely determine — along near-parallel lines
    of action, a push that turns little or whose force is small against its noise (a
    plain fit put 1 kHz probe contacts 4–13 mm off, 1–5 mm corrected; over 167 simulated
    contacts at 50 Hz–10 kHz the median error fell from 1.37 to 0.91 mm, the 90th
    percentile from 8.6 to 4.4 mm).

    Taken off as ``ata − κ corr``, ``atb + κ corr_b`` with ``κ = clip(μ − 1, 0, 1)``, μ the
    least generalized eigenvalue of (``ata``, ``corr``): whole where the data holds at
    least twice the noise in every direction, in part where it holds less (the corrected
    estimate would not be stable), not at all where the lines say nothing beyond their
    noise. Returns the corrected ``ata`` and ``atb``."""
    try:
        low = np.linalg.cholesky(corr)
    except np.linalg.LinAlgError:  # no noise to take off (σ_f 0, or every frame masked)
        return ata, atb
    li = np.linalg.inv(low)
    mu = np.linalg.eigvalsh(li @ ata @ li.transpose(0, 2, 1))[:, 0]
    kappa = np.clip(mu - 1.0, 0.0, 1.0)
    return ata - kappa[:, None, None] * corr, atb + kappa[:, None] * corr_b


def _offset_cov(
    p: F64,
    rot: F64,
    trans: F64,
    a: F64,
    aw: F64,
    reg_inv: F64,
    sigma_f: float,
    sigma_m: float,
    offset: tuple[float, float],
) -> F64:
    """Covariance (B, 3, 3) of the point from a shared offset (δF, δM) of σ ``offset``:
    the residual ``P_k × F_k − M_k`` moves by ``[P_k]× δF − δM`` in every frame, and the
    weighted fit by ``−(AᵀWA)⁻¹ AᵀW J δ``."""
    nb, k = a.shape[0], a.shape[1]
    pk = np.einsum("bkij,bj->bki", rot, p) + trans
    n2 = np.sum(pk * pk, axis=2)
    u = pk / np.sqrt(np.maximum(n2, 1e-18))[..., None]
    w_par = 1.0 / sigma_m
    w_perp = 1.0 / np.sqrt(sigma_m**2 + sigma_f**2 * n2)
    jac = np.empty((nb, k, 3, 6))
    jac[..., :3] = skew(pk.reshape(-1, 3)).reshape(nb, k, 3, 3)
    jac[..., 3:] = -np.eye(3)
    gu = (w_par - w_perp)[..., None] * u
    jw = (
        w_perp[..., None, None] * jac
        + gu[..., :, None] * np.einsum("bki,bkij->bkj", u, jac)[..., None, :]
    )
    g: F64 = -reg_inv @ (aw.reshape(nb, 3 * k, 3).transpose(0, 2, 1) @ jw.reshape(nb, 3 * k, 6))
    var = np.array([offset[0] ** 2] * 3 + [offset[1] ** 2] * 3)
    out: F64 = np.einsum("bij,j,bkj->bik", g, var, g)
    return out


JACKKNIFE_BLOCKS = 6
JACKKNIFE_TERM = 100.0  # bodies whose fit term is within this of the best get a jackknife


def block_jackknife(
    force: F64,
    moment: F64,
    rot: F64,
    trans: F64,
    sigma_f: float,
    sigma_m: float,
    prior_m: float,
    blocks: int = JACKKNIFE_BLOCKS,
) -> F64 | None:
    """The delete-a-block jackknife's covariance (B, 3, 3) of :func:`fit_points_full`'s
    points: ``blocks`` contiguous blocks of frames, each left out in turn and the fit made
    again (from least squares and one reweighting; every candidate and block in one masked
    call). None with fewer than three frames a block. Shapes as :func:`fit_points`."""
    nb, k = rot.shape[0], len(force)
    if k < 3 * blocks:
        return None
    edges = np.linspace(0, k, blocks + 1).round().astype(int)
    block = np.searchsorted(edges, np.arange(k), side="right") - 1  # (K,)
    keep = block[None, :] != np.arange(blocks)[:, None]  # (blocks, K)
    pj = fit_points_full(
        force,
        moment,
        np.repeat(rot, blocks, axis=0),
        np.repeat(trans, blocks, axis=0),
        sigma_f,
        sigma_m,
        1,
        prior_m,
        mask=np.tile(keep, (nb, 1)),
    ).p.reshape(nb, blocks, 3)
    dev = pj - pj.mean(axis=1, keepdims=True)
    out: F64 = (blocks - 1) / blocks * np.einsum("bji,bjk->bik", dev, dev)
    return out


def _with_jackknife(cov: F64, jack: F64) -> tuple[F64, F64]:
    """The fits' covariances (B, 3, 3) widened to their delete-a-block jackknife's ``jack``
    where that is larger (in the covariance's own metric, axis by axis): errors that
    persist from frame to frame — the slow part of the compensation's error, a timing
    offset on a moving robot — move the point along near-parallel lines more than white
    noise says, and leaving out contiguous blocks of frames shows it. Also returns by how
    much (B,): the largest growth of a variance, ≥ 1 — how much less the frames know than
    white noise says."""
    growth = np.ones(len(cov))
    out = np.empty_like(cov)
    for i in range(len(cov)):
        lam, vec = np.linalg.eigh(0.5 * (cov[i] + cov[i].T))
        if not (np.isfinite(jack[i]).all() and lam[0] > 0):
            out[i] = cov[i]
            continue
        root = vec * np.sqrt(lam)  # cov = root rootᵀ
        inv_root = (vec / np.sqrt(lam)).T
        mu, v = np.linalg.eigh(inv_root @ jack[i] @ inv_root.T)
        grown = (v * np.maximum(mu, 1.0)) @ v.T
        out[i] = root @ grown @ root.T
        growth[i] = max(1.0, float(mu[-1]))
    return out, growth


def _substantial(urdf: Urdf, link: str) -> bool:
    lk = urdf.links[link]
    if any(g.kind != "mesh" for g in lk.collisions):
        return True
    if lk.inertial is not None and lk.inertial.mass > 0:
        return True
    return any(
        np.linalg.norm(urdf.joints[j].parent_T_joint.translation) > 1e-6
        for j in urdf.child_joints.get(link, [])
    )


def _nearest_link(model: RobotModel, body: int, p_body: F64) -> tuple[str, float]:
    links = model.bodies[body].body_T_link
    best = (next(iter(links)), float("inf"))
    for ln, pose in links.items():
        if not _substantial(model.urdf, ln):
            continue
        p_l = pose.rotation.T @ (p_body - pose.translation)
        d = distance_to_link(model.urdf, ln, p_l)[0]
        if d < best[1]:
            best = (ln, d)
    return best


def candidate_bodies(model: RobotModel) -> list[int]:
    """Bodies a contact can be on: every moving one, and the links fixed below the sensor when
    they have substance (a base sensor's robot base can be hit too)."""
    first = 0 if any(_substantial(model.urdf, ln) for ln in model.bodies[0].body_T_link) else 1
    return list(range(first, len(model.bodies)))


def body_poses(model: RobotModel, q: F64, bodies: list[int]) -> dict[int, tuple[F64, F64]]:
    """``sensor_T_body`` per frame for ``bodies``: (R (K, 3, 3), p (K, 3)) each; body 0 is
    the sensor frame itself."""
    frames = [model.bodies[b].frame for b in bodies if b > 0]
    poses = link_poses(model, q, frames)
    k = len(q)
    out = {}
    for b in bodies:
        if b == 0:
            out[b] = (np.broadcast_to(np.eye(3), (k, 3, 3)), np.zeros((k, 3)))
        else:
            out[b] = poses[model.bodies[b].frame]
    return out


def assign_link(model: RobotModel, q: F64, p_sensor: F64) -> tuple[str, F64, float]:
    """The link nearest to a sensor-frame point at one pose ``q`` (J,): (link, point in the
    link frame, distance to the link's geometry)."""
    bodies = candidate_bodies(model)
    poses = body_poses(model, q[None], bodies)
    best: tuple[str, F64, float] = ("", np.full(3, np.nan), float("inf"))
    for b in bodies:
        r, t = poses[b]
        p_body = r[0].T @ (p_sensor - t[0])
        link, dist = _nearest_link(model, b, p_body)
        if dist < best[2]:
            pose = model.bodies[b].body_T_link[link]
            best = (link, pose.rotation.T @ (p_body - pose.translation), dist)
    return best


TURN_Z = 1.5  # a turn counts when its spread is this many times what noise alone gives
#: ... or when its excess over the noise is this many of its standard errors, taken over a
#: quarter of the frames (neighbouring frames' noise may be correlated: a sensor's filter)
TURN_SIGNIFICANT, TURN_FRAMES_PER_SAMPLE = 3.0, 4.0


def _turns(r: F64, force: F64, sigma_f: float) -> bool:
    """Whether the force's direction, in the body's frame (``r`` (K, 3, 3) its rotations),
    turns by more than its noise: the RMS angle of the unit directions from their mean
    against the angle that the force noise ``sigma_f`` (per axis) alone would give, either
    :data:`TURN_Z` times it or significantly more over the K frames (the mean square angle
    over the noise's beyond :data:`TURN_SIGNIFICANT` standard errors, ``√(1/K)`` each, on
    K / :data:`TURN_FRAMES_PER_SAMPLE` frames). A push that never turns has lines of action
    that meet nowhere: their least-squares point is noise, however small its formal σ. A
    light push turns by less than its noise a frame, and its hundreds of frames show it
    (a 2 N push at 100 Hz turning 26°: 1.38 times the noise's angle over 276 frames)."""
    f_body = np.einsum("kji,kj->ki", r, force)
    fn = np.linalg.norm(f_body, axis=1)
    u = f_body / fn[:, None]
    mean = u.sum(axis=0)
    norm = float(np.linalg.norm(mean))
    if not norm > 0:  # forces that cancel: no direction to turn from
        return True
    mean /= norm
    spread = float(np.sqrt(np.mean(np.sum(np.cross(u, mean) ** 2, axis=1))))
    noise = float(np.sqrt(np.mean(2.0 * sigma_f**2 / fn**2)))
    if spread > TURN_Z * noise:
        return True
    samples = len(force) / TURN_FRAMES_PER_SAMPLE
    excess = (spread / noise) ** 2 - 1.0 if noise > 0 else 0.0
    return bool(samples >= 1 and excess > TURN_SIGNIFICANT / math.sqrt(samples))


def _mean_direction(r: F64, force: F64) -> F64:
    """Unit mean of the force in a moving frame (``r`` (K, 3, 3) its rotations): (3,)."""
    f_body = np.einsum("kji,kj->ki", r, force)
    u = f_body / np.linalg.norm(f_body, axis=1, keepdims=True)
    m = u.sum(axis=0)
    n = float(np.linalg.norm(m))
    out: F64 = m / n if n > 0 else np.full(3, np.nan)
    return out


def common_chi2(
    p: F64, rot: F64, trans: F64, force: F64, moment: F64, sigma_f: float, sigma_m: float
) -> F64:
    """χ² of every candidate's point (B, 3) under one weighting for all (B,): each frame's
    moment residual ``P_k × F_k − M_k`` over the lever noise of the candidates' median
    distance from the sensor at that frame. The fits' own χ² weigh each candidate by its
    own point's lever, which favours points far from the sensor (larger noise, smaller
    χ²); compared under one weighting, bodies differ only in how well their lines meet."""
    pk = np.einsum("bkij,bj->bki", rot, p) + trans  # (B, K, 3)
    r = np.cross(pk, force[None]) - moment[None]
    n2 = np.nanmedian(np.sum(pk * pk, axis=2), axis=0)  # (K,)
    lever = sigma_m**2 + sigma_f**2 * n2
    out: F64 = np.sum(np.sum(r * r, axis=2) / lever[None], axis=1)
    return out


def _fit_terms(fit: Fit, common: F64) -> F64:
    """How much worse each body's lines meet than the best's (B,), in units of the best
    fit's residual variance and frame correlation, under its own weighting and under the
    common one: a difference only one of them shows is the weighting's, not the data's, so
    a body pays the lesser of the two (∞ for a fit that failed)."""
    finite = np.isfinite(fit.chi2)
    terms = []
    for chi2 in (fit.chi2, common):
        c = np.where(finite, chi2, np.inf)
        best = int(np.argmin(c))
        unit = max(1.0, float(c[best]) / fit.dof) * float(fit.vif[best])
        terms.append((c - c[best]) / unit)
    out: F64 = np.minimum(*terms)
    return out


def _hypotheses(
    model: RobotModel,
    bodies: list[int],
    fit: Fit,
    common: F64,
    turning: list[bool],
    directions: list[F64],
    surfaces: Surfaces,
    settings: LocalizeSettings,
) -> list[Hypothesis]:
    """Every (link, surface point) hypothesis of every candidate body, scored."""
    es = settings.evidence
    finite = np.isfinite(fit.chi2)
    if not finite.any():
        return []
    fit_terms = _fit_terms(fit, common)
    out: list[Hypothesis] = []
    for i, b in enumerate(bodies):
        if not finite[i]:
            continue
        fit_term = float(fit_terms[i])
        cov = fit.cov[i]
        pushes = bool(np.isfinite(directions[i]).all())  # (forces that cancel have none)
        if not turning[i] and pushes:  # lines that never turn: the point is anywhere on them
            cov = cov + settings.prior_m**2 * np.outer(directions[i], directions[i])
        for ln, pose in model.bodies[b].body_T_link.items():
            if not _substantial(model.urdf, ln):
                continue
            rot = pose.rotation
            p_l = rot.T @ (fit.p[i] - pose.translation)
            c_l = rot.T @ cov @ rot
            d_l = rot.T @ directions[i]
            tri = surfaces.surface(ln)
            # off the modelled surface: near the link's skeleton (no shapes), within the
            # tolerance of its primitives (stand-ins), near its meshes (a hull around it)
            mesh_d = surfaces.distance(ln, p_l)
            if tri is None:
                off, d = 0.0, distance_to_link(model.urdf, ln, p_l)[0] / es.skeleton_sigma_m
            elif mesh_d is None:
                d = distance_to_link(model.urdf, ln, p_l)[0] / es.primitive_sigma_m
                off = es.off_primitive_penalty
            else:
                off, d = es.off_mesh_penalty, mesh_d / es.skeleton_sigma_m
            out.append(Hypothesis(ln, b, p_l, c_l, fit_term + off + d * d, d * d, math.nan, False))
            if tri is None or not pushes:
                continue
            sg = es.primitive_sigma_m if mesh_d is None else es.surface_sigma_m
            for p_s, c_s, d2, cos_in, n in surface_hypotheses(tri, p_l, c_l, d_l, es, sg):
                score = fit_term + distance_penalty(d2, es) + incidence_penalty(cos_in, es)
                out.append(Hypothesis(ln, b, p_s, c_s, score, d2, cos_in, True, 0.0, n))
    weigh(out)
    return out


def _room(
    model: RobotModel,
    h: Hypothesis,
    at_peak: dict[int, tuple[F64, F64]],
    surfaces: Surfaces,
    reach_m: float,
) -> float:
    """How far the outward normal from a surface hypothesis' point runs before it meets
    the robot again (any link's shapes, posed at the peak), up to ``reach_m``; 0 when the
    first face it meets is one it leaves through: the point lies inside another shape (a
    mesh of overlapping shells, or a neighbouring link), where no obstacle can touch it."""
    assert h.normal_link is not None
    r, t = at_peak[h.body]
    pose = model.bodies[h.body].body_T_link[h.link]
    m = r @ pose.rotation
    o_s = m @ h.p_link + r @ pose.translation + t
    n_s = m @ h.normal_link
    o_s = o_s + 1e-3 * n_s  # off the surface it starts on
    best = reach_m
    for b, (rb, tb) in at_peak.items():
        for ln, lp in model.bodies[b].body_T_link.items():
            surf = surfaces.surface(ln)
            if surf is None:
                continue
            ml = rb @ lp.rotation
            tl = rb @ lp.translation + tb
            d_l = ml.T @ n_s
            hit = mesh_entry(surf, ml.T @ (o_s - tl), d_l, exits=True, reach=best)
            if hit is not None and hit[0] < best:
                best = hit[0] if float(hit[1] @ d_l) < 0 else 0.0  # entering, or leaving
    return best + 1e-3 if best > 0 else 0.0


def _in_sensor(model: RobotModel, h: Hypothesis, r: F64, t: F64) -> tuple[F64, F64]:
    """A hypothesis' point and covariance in the sensor frame at the pose ``(r, t)``
    (``sensor_T_body``, shapes (3, 3) and (3,))."""
    pose = model.bodies[h.body].body_T_link[h.link]
    m = r @ pose.rotation
    return m @ h.p_link + r @ pose.translation + t, m @ h.cov_link @ m.T


def localize(
    model: RobotModel,
    q: F64,
    force: F64,
    moment: F64,
    peak: int,
    settings: LocalizeSettings,
    sigma_f: float = 0.2,
    sigma_m: float = 0.01,
    poses: dict[int, tuple[F64, F64]] | None = None,
    surfaces: Surfaces | None = None,
    offset: tuple[float, float] | None = None,
) -> Localization:
    """Localize one contact from its frames.

    Parameters
    ----------
    q : ndarray, shape (K, J)
        Joint positions of the event's frames.
    force, moment : ndarray, shape (K, 3)
        External wrench of those frames, sensor frame.
    peak : int
        Index (into the K frames) of the peak.
    sigma_f, sigma_m : float
        Noise per axis of the external force (N) and moment (N·m), from collision-free time.
    poses : dict, optional
        ``body_poses(model, q, candidate_bodies(model))`` when the caller has it (one call for
        many events is cheaper than one each).
    surfaces : Surfaces, optional
        The links' shapes, meshes included when their files are found (default: the URDF's
        primitives only).
    offset : (float, float), optional
        σ per axis of the wrench offset the contact's frames share (N, N·m), from
        :func:`ftlog.detect.residual.offset_sigma`.
    """
    fn = np.linalg.norm(force, axis=1)
    use = np.flatnonzero(fn >= settings.min_fraction * fn[peak])
    if use.size > settings.max_frames:
        use = use[np.linspace(0, use.size - 1, settings.max_frames).round().astype(int)]
    nan3 = np.full(3, np.nan)
    if use.size < 2:
        return Localization(
            None,
            nan3,
            nan3,
            float("nan"),
            0.0,
            float("inf"),
            int(use.size),
            False,
            "fewer than two loaded frames",
        )
    bodies = candidate_bodies(model)
    rows = np.concatenate((use, [peak]))
    if poses is None:
        poses = body_poses(model, q[rows], bodies)
    else:
        poses = {b: (poses[b][0][rows], poses[b][1][rows]) for b in bodies}
    rs = np.stack([np.broadcast_to(poses[b][0][:-1], (use.size, 3, 3)) for b in bodies])
    ts = np.stack([poses[b][1][:-1] for b in bodies])
    fit = fit_points_full(
        force[use],
        moment[use],
        rs,
        ts,
        sigma_f,
        sigma_m,
        prior_m=settings.prior_m,
        offset=offset,
    )
    surf = surfaces or Surfaces(model.urdf)
    common = common_chi2(fit.p, rs, ts, force[use], moment[use], sigma_f, max(sigma_m, 1e-9))
    # the jackknife for the bodies whose lines meet nearly as well as the best's (the others'
    # hypotheses weigh nothing): one call for them all
    near = np.flatnonzero(_fit_terms(fit, common) <= JACKKNIFE_TERM)
    jack = np.zeros_like(fit.cov)
    if near.size:
        jn = block_jackknife(
            force[use], moment[use], rs[near], ts[near], sigma_f, sigma_m, settings.prior_m
        )
        if jn is not None:
            jack[near] = jn
    cov, growth = _with_jackknife(fit.cov, jack)
    fit = fit._replace(cov=cov, vif=fit.vif * growth)
    cands: list[Candidate] = []
    for i, b in enumerate(bodies):  # each body's own fit, for the report (no meshes needed)
        link, dist = _nearest_link(model, b, fit.p[i])
        pose = model.bodies[b].body_T_link[link]
        p_l = pose.rotation.T @ (fit.p[i] - pose.translation)
        cands.append(
            Candidate(
                link,
                b,
                p_l,
                float(fit.residual_m[i]),
                float(fit.cond[i]),
                float(fit.sigma_m[i]),
                dist,
            )
        )
    turning = [_turns(poses[b][0][:-1], force[use], sigma_f) for b in bodies]
    directions = [_mean_direction(poses[b][0][:-1], force[use]) for b in bodies]
    hyps = _hypotheses(
        model,
        bodies,
        fit,
        common,
        turning,
        directions,
        surf,
        settings,
    )
    if not hyps:
        return Localization(
            None,
            nan3,
            nan3,
            float(np.nanmin(fit.residual_m)),
            float(np.nanmax(fit.cond)),
            float("inf"),
            int(use.size),
            False,
            "no link surface the force pushes into",
            cands,
        )
    at_peak = {b: (poses[b][0][-1], poses[b][1][-1]) for b in bodies}
    es = settings.evidence
    for h in hyps:  # room for an obstacle in front of the likelier surface points
        if h.on_surface and h.share > 1e-4:
            h.score += room_penalty(_room(model, h, at_peak, surf, es.obstacle_m), es)
    weigh(hyps)
    k_best = min(range(len(hyps)), key=lambda j: hyps[j].score)
    chosen = hyps[k_best]
    ci = bodies.index(chosen.body)
    in_s = [_in_sensor(model, h, *at_peak[h.body]) for h in hyps]
    p_sensor = in_s[k_best][0]
    r95 = radius95(
        np.array([x[0] for x in in_s]),
        np.array([x[1] for x in in_s]),
        np.array([h.share for h in hyps]),
        p_sensor,
    )
    link_share: dict[str, float] = {}
    for h in hyps:
        link_share[h.link] = link_share.get(h.link, 0.0) + h.share
    others = [j for j, h in enumerate(hyps) if h.link != chosen.link]
    runner = None
    if others:
        o = min(others, key=lambda j: hyps[j].score)
        runner = RunnerUp(hyps[o].link, hyps[o].p_link, in_s[o][0], link_share[hyps[o].link])
    sigma = float(np.sqrt(max(float(np.linalg.eigvalsh(chosen.cov_link).max()), 0.0)))
    reason = ""
    if chosen.on_surface and chosen.d2 > es.consistent_d2:
        reason = (
            f"no surface point consistent with the lines of action (the nearest, on "
            f"{chosen.link}, is {math.sqrt(chosen.d2):.1f}σ off)"
        )
    elif r95 > settings.max_r95_m:
        what = (
            "the force's direction never turns beyond its noise"
            if not turning[ci]
            else f"lines of action near-parallel (cond {float(fit.cond[ci]):.3g})"
        )
        alt = (
            f"; {chosen.link} {link_share[chosen.link]:.0%} against {runner.link} "
            f"{runner.share:.0%}"
            if runner is not None and runner.share > 0.01
            else ""
        )
        reason = f"uncertain: r95 {r95 * 1e3:.0f} mm ({what}{alt})"
    ok = not reason
    return Localization(
        chosen.link if ok else None,
        chosen.p_link if ok else nan3,
        p_sensor if ok else nan3,
        float(fit.residual_m[ci]),
        float(fit.cond[ci]),
        sigma,
        int(use.size),
        ok,
        reason,
        cands,
        r95,
        link_share[chosen.link],
        runner,
        chosen.on_surface,
        hyps,
    )


def shape_misfit(
    model: RobotModel, locs: list[Localization], surfaces: Surfaces | None, least: int = 3
) -> float | None:
    """How far this session's contacts lie from the shapes they are put on: the median,
    over the localized contacts whose lines alone pin the point (its body's fit within
    ``3 mm``, σ), of the fit's distance from the chosen link's meshes or primitives (m);
    None with fewer than ``least`` such contacts."""
    d = []
    for loc in locs:
        if not loc.localized or loc.link is None or surfaces is None:
            continue
        if surfaces.surface(loc.link) is None:  # a skeleton is no surface to miss
            continue
        body = model.link_body()[loc.link][0]
        fits = [c for c in loc.candidates if c.body == body and c.sigma_m < 0.003]
        if not fits:
            continue
        c = fits[0]
        pc = model.bodies[c.body].body_T_link[c.link]
        pl = model.bodies[c.body].body_T_link[loc.link]
        p_body = pc.rotation @ c.p_body + pc.translation
        p = pl.rotation.T @ (p_body - pl.translation)
        mesh_d = surfaces.distance(loc.link, p)
        d.append(mesh_d if mesh_d is not None else distance_to_link(model.urdf, loc.link, p)[0])
    return float(np.median(d)) if len(d) >= least else None
