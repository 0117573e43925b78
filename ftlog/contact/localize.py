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

The link is chosen from the residuals (on a moving robot only the true body — and bodies
that did not move relative to it during the contact — make the lines meet) and then from
geometry: among the bodies whose residual is within ``tie_factor`` of the best, the one
whose links (collision shapes, else skeleton) come closest to the point. A contact whose
lines are near-parallel in the chosen frame (the point is unknown along them) is reported
unlocalized instead of as a wrong point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.geometry import distance_to_link
from ftlog.contact.surface import Surfaces, first_entry
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.rnea import link_poses
from ftlog.dynamics.urdf import Urdf

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class LocalizeSettings:
    """Options of the default (link-frame least-squares) method."""

    min_fraction: float = 0.3  # frames whose |F| is at least this fraction of the peak's
    max_frames: int = 600
    tie_factor: float = 1.5
    tie_abs_m: float = 5e-4
    min_cond: float = 0.005  # ≈ 0.3° of spread between the lines
    max_sigma_m: float = 0.02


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
        Largest standard deviation of the point from the fit's residuals.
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
    nb, k = rot.shape[0], len(force)
    fn = np.linalg.norm(force, axis=1)
    a = np.einsum("kij,bkjl->bkil", -skew(force), rot)  # (B, K, 3, 3)
    b = moment[None] - np.cross(trans, force[None])  # (B, K, 3)
    a_n = a / fn[None, :, None, None]
    b_n = b / fn[None, :, None]

    def normal(aa: F64, bb: F64) -> tuple[F64, F64]:
        a2 = aa.reshape(nb, 3 * k, 3)
        return a2.transpose(0, 2, 1) @ a2, np.einsum("bni,bn->bi", a2, bb.reshape(nb, 3 * k))

    ata_n, atb = normal(a_n, b_n)
    try:
        p = _solve3(ata_n, atb)
    except np.linalg.LinAlgError:
        nan = np.full(nb, np.nan)
        return np.full((nb, 3), np.nan), np.full(nb, np.inf), np.zeros(nb), nan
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
        try:
            p = _solve3(ata, atb)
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
    scale = np.maximum(1.0, np.sum(rw**2, axis=(1, 2)) / dof)
    cov = np.linalg.pinv(ata) * scale[:, None, None]
    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(cov).max(axis=1), 0.0))
    return p, resid, cond, sigma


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


def _nearest_link(
    model: RobotModel, body: int, p_body: F64, surfaces: Surfaces | None = None
) -> tuple[str, float]:
    links = model.bodies[body].body_T_link
    best = (next(iter(links)), float("inf"))
    for ln, pose in links.items():
        if not _substantial(model.urdf, ln):
            continue
        p_l = pose.rotation.T @ (p_body - pose.translation)
        mesh_d = surfaces.distance(ln, p_l) if surfaces is not None else None
        d = mesh_d if mesh_d is not None else distance_to_link(model.urdf, ln, p_l)[0]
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


def _turns(r: F64, force: F64, sigma_f: float) -> bool:
    """Whether the force's direction, in the body's frame (``r`` (K, 3, 3) its rotations),
    turns by more than its noise: the RMS angle of the unit directions from their mean
    against ``TURN_Z`` times the angle that the force noise ``sigma_f`` (per axis) alone
    would give. A push that never turns has lines of action that meet nowhere: their
    least-squares point is noise, however small its formal σ."""
    f_body = np.einsum("kji,kj->ki", r, force)
    fn = np.linalg.norm(f_body, axis=1)
    u = f_body / fn[:, None]
    mean = u.sum(axis=0)
    mean /= np.linalg.norm(mean)
    spread = float(np.sqrt(np.mean(np.sum(np.cross(u, mean) ** 2, axis=1))))
    noise = float(np.sqrt(np.mean(2.0 * sigma_f**2 / fn**2)))
    return spread > TURN_Z * noise


def _on_surface(
    model: RobotModel,
    tied: list[Candidate],
    poses: dict[int, tuple[F64, F64]],
    force: F64,
    chosen: Candidate,
    n_frames: int,
    settings: LocalizeSettings,
    surfaces: Surfaces,
) -> Localization | None:
    """The contact where the mean line of action of the candidates' fits, followed along
    the force, first enters a link's surface (:mod:`ftlog.contact.surface`); None when no
    line enters a shape at a usable angle, or its point is too uncertain."""
    best: tuple[float, Candidate, str, F64, float] | None = None
    ref: tuple[F64, F64] | None = None
    for c in tied:
        r, t = poses[c.body]
        f_body = np.einsum("kji,kj->ki", r[:-1], force)  # R^T f: the force in the body
        d_body = f_body.sum(axis=0)
        if not float(np.linalg.norm(d_body)) > 0:
            continue
        d_body = d_body / np.linalg.norm(d_body)
        pose_c = model.bodies[c.body].body_T_link[c.link]
        o_body = pose_c.rotation @ c.p_body + pose_c.translation  # on the fit's line
        o_s, d_s = r[-1] @ o_body + t[-1], r[-1] @ d_body  # the sensor frame at the peak
        if ref is None:
            ref = (o_s, d_s)
        for link, pose in model.bodies[c.body].body_T_link.items():
            o_l = pose.rotation.T @ (o_body - pose.translation)
            d_l = pose.rotation.T @ d_body
            hit = first_entry(surfaces, link, o_l, d_l)
            if hit is None or hit[2] < 0.05:  # a grazing line says nothing
                continue
            lam, p_l, cos_in = hit
            lam_s = float((o_s + lam * d_s - ref[0]) @ ref[1])  # along one common line
            if best is None or lam_s < best[0]:
                best = (lam_s, c, link, p_l, cos_in)
    if best is None:
        return None
    _, c, link, p_l, cos_in = best
    sigma = c.residual_m / cos_in
    if sigma > settings.max_sigma_m:
        return None
    r, t = poses[c.body]
    pose = model.bodies[c.body].body_T_link[link]
    p_sensor = r[-1] @ (pose.rotation @ p_l + pose.translation) + t[-1]
    return Localization(
        link,
        p_l,
        p_sensor,
        c.residual_m,
        chosen.cond,
        sigma,
        n_frames,
        True,
        f"on the surface: lines near-parallel (cond {chosen.cond:.3g}), where they enter "
        f"{link}'s collision shape (incidence cos {cos_in:.2f})",
        [c],
    )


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
    cands: list[Candidate] = []
    rs = np.stack([np.broadcast_to(poses[b][0][:-1], (use.size, 3, 3)) for b in bodies])
    ts = np.stack([poses[b][1][:-1] for b in bodies])
    ps, resids, conds, sigmas = fit_points(force[use], moment[use], rs, ts, sigma_f, sigma_m)
    for i, b in enumerate(bodies):
        p, resid, cond, sigma = ps[i], float(resids[i]), float(conds[i]), float(sigmas[i])
        link, dist = _nearest_link(model, b, p, surfaces)
        pose = model.bodies[b].body_T_link[link]
        p_l = pose.rotation.T @ (p - pose.translation)
        cands.append(Candidate(link, b, p_l, resid, cond, sigma, dist))
    best_res = min(c.residual_m for c in cands)
    tied = [c for c in cands if c.residual_m <= best_res * settings.tie_factor + settings.tie_abs_m]
    chosen = min(tied, key=lambda c: (c.distance_m, c.residual_m))
    r, t = poses[chosen.body]
    pose = model.bodies[chosen.body].body_T_link[chosen.link]
    p_body = pose.rotation @ chosen.p_body + pose.translation
    p_sensor = r[-1] @ p_body + t[-1]
    turns = _turns(poses[chosen.body][0][:-1], force[use], sigma_f)
    ok = turns and chosen.cond >= settings.min_cond and chosen.sigma_m <= settings.max_sigma_m
    if not ok:
        # the lines do not meet (a push that never turns): where they enter the surface
        surf = _on_surface(
            model,
            tied,
            poses,
            force[use],
            chosen,
            int(use.size),
            settings,
            surfaces or Surfaces(model.urdf),
        )
        if surf is not None:
            return surf
    reason = (
        ""
        if ok
        else (
            f"lines of action near-parallel (cond {chosen.cond:.3g}, sigma {chosen.sigma_m:.3g} m)"
            if turns
            else "the force's direction never turns beyond its noise (the point is unknown "
            "along the line, and no collision shape of the link says where it enters)"
        )
    )
    return Localization(
        chosen.link if ok else None,
        chosen.p_body if ok else nan3,
        p_sensor if ok else nan3,
        chosen.residual_m,
        chosen.cond,
        chosen.sigma_m,
        int(use.size),
        ok,
        reason,
        cands,
    )
