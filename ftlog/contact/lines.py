"""The point where a contact's lines of action meet, in each candidate body's frame.

Each frame k of a contact gives a line of action (Eq. 3): the points P (sensor frame) with
``P × F_k = M_k``. The contact point is fixed on a body, not in the sensor frame, so with
``P = R_k p + t_k`` (``sensor_T_body`` at frame k) every frame gives two independent linear
equations in the body-frame point ``p``::

    -[F_k]× R_k p = M_k - t_k × F_k

Stacked over the frames and solved by least squares, this weights each frame by what it
knows: the moment residual's noise (sensor moment noise plus lever arm times force noise) is
the same in every frame, while the constraint a frame puts on ``p`` grows with |F_k|. The
distance of line k from the point is its moment residual divided by |F_k|.

:func:`fit_points_full` fits B candidates at once; :func:`fit_line_sets` fits the candidates
of many contacts at once (their frames padded to a multiple of :data:`PAD_FRAMES` and
masked), so that a session's contacts cost a few large array operations instead of
thousands of small ones. A contact's fit does not depend on the contacts it is fitted with.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from ftlog.rows import row_dots

F64 = NDArray[np.float64]
T = TypeVar("T")


def skew(v: F64) -> F64:
    """Cross-product matrices of vectors ``v`` of shape (..., 3): shape (..., 3, 3)."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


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


def _mv(m: F64, x: F64) -> F64:
    """``m @ x`` for stacks of 3×3 matrices ``m`` (..., 3, 3) and vectors ``x`` (..., 3)
    that broadcast against them: (..., 3) (three broadcast products: numpy's einsum and
    matmul take several times longer on stacks this small)."""
    out: F64 = (
        m[..., 0] * x[..., None, 0] + m[..., 1] * x[..., None, 1] + m[..., 2] * x[..., None, 2]
    )
    return out


def _vm(x: F64, m: F64) -> F64:
    """``xᵀ m`` (that is ``mᵀ x``) for vectors ``x`` (..., 3) and matrices ``m`` (..., 3, C)
    that broadcast: (..., C)."""
    if x.shape[:-1] == m.shape[:-2]:  # no broadcasting: einsum takes half the time here
        same: F64 = np.einsum("...i,...ij->...j", x, m)
        return same
    out: F64 = (
        x[..., 0, None] * m[..., 0, :]
        + x[..., 1, None] * m[..., 1, :]
        + x[..., 2, None] * m[..., 2, :]
    )
    return out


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
    dof : ndarray, shape (B,)
        Its degrees of freedom (two per frame used, less three; at least 1).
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
    dof: NDArray[np.int64]
    vif: F64

    def rows(self, sl: slice) -> Fit:
        """The fits of candidates ``sl``."""
        return Fit(
            self.p[sl],
            self.residual_m[sl],
            self.cond[sl],
            self.sigma_m[sl],
            self.cov[sl],
            self.chi2[sl],
            self.dof[sl],
            self.vif[sl],
        )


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
    offset: tuple[float, float] | F64 | None = None,
    mask: NDArray[np.bool_] | None = None,
    strict: bool = False,
) -> Fit:
    """:func:`fit_points` with the covariance, χ² and frame correlation of each fit
    (:class:`Fit`).

    Parameters
    ----------
    force, moment : ndarray, shape (K, 3) or (B, K, 3)
        The lines of action, sensor frame: shared by the B candidates, or each its own.
    rot, trans : ndarray, shapes (B, K, 3, 3) and (B, K, 3)
        ``sensor_T_frame`` per candidate and frame.
    offset : (float, float) or ndarray of shape (B, 2), optional
        The σ per axis (N, N·m) of a wrench offset all frames share (the compensation's
        slow error, :func:`ftlog.detect.residual.offset_sigma`), whose effect on the point
        joins the covariance: near-parallel lines make it large along them, however many
        frames there are.
    mask : ndarray of bool, shape (B, K), optional
        The frames each candidate uses (the others weigh nothing: a jackknife's blocks left
        out, or padding).
    strict : bool
        Raise :class:`numpy.linalg.LinAlgError` where a system cannot be solved, instead of
        giving the candidates NaN points (or the previous reweighting's): a batch of
        contacts is then fitted one at a time.
    """
    try:
        return _fit_points(
            force,
            moment,
            rot,
            trans,
            sigma_f,
            sigma_m,
            iterations,
            prior_m,
            offset,
            mask,
            strict,
        )
    except np.linalg.LinAlgError:  # (NaN or infinite lines)
        if strict:
            raise
        return _failed(rot.shape[0], rot.shape[1] if mask is None else mask.sum(axis=1))


def _failed(nb: int, used: int | NDArray[np.int64]) -> Fit:
    """The fits of ``nb`` candidates that could not be made: NaN points."""
    nan = np.full(nb, np.nan)
    return Fit(
        np.full((nb, 3), np.nan),
        np.full(nb, np.inf),
        np.zeros(nb),
        nan,
        np.full((nb, 3, 3), np.nan),
        nan,
        np.broadcast_to(np.maximum(1, 2 * np.asarray(used, dtype=np.int64) - 3), (nb,)).copy(),
        np.ones(nb),
    )


def _fit_points(
    force: F64,
    moment: F64,
    rot: F64,
    trans: F64,
    sigma_f: float,
    sigma_m: float,
    iterations: int,
    prior_m: float,
    offset: tuple[float, float] | F64 | None,
    mask: NDArray[np.bool_] | None,
    strict: bool,
) -> Fit:
    """:func:`fit_points_full`; where a reweighting cannot be solved (not ``strict``), the
    one before it is kept."""
    nb, k = rot.shape[0], rot.shape[1]
    force = np.broadcast_to(force, (nb, k, 3))
    moment = np.broadcast_to(moment, (nb, k, 3))
    fn = np.sqrt(row_dots(force, force))  # (B, K)
    a = -skew(force) @ rot  # (B, K, 3, 3); matmul: einsum here is 5× slower
    b = moment - np.cross(trans, force)  # (B, K, 3)
    if mask is not None:  # (B, K): frames a candidate leaves out weigh nothing
        a = a * mask[:, :, None, None]
        b = b * mask[:, :, None]
    a_n = a / fn[:, :, None, None]
    b_n = b / fn[:, :, None]

    def normal(aa: F64, bb: F64) -> tuple[F64, F64]:
        a2 = aa.reshape(nb, 3 * k, 3)
        return a2.transpose(0, 2, 1) @ a2, (bb.reshape(nb, 1, 3 * k) @ a2)[:, 0]

    ata_n, atb = normal(a_n, b_n)
    mk = np.ones((nb, k)) if mask is None else mask.astype(np.float64)
    used = mk.sum(axis=1)  # (B,) frames each candidate uses
    # the first pass weighs frame k by 1/|F_k|²: its noise term (see _eiv) is 2σ_f²/|F_k|² I
    w_n = mk * (2.0 / fn**2)
    rt = _vm(trans, rot)  # (B, K, 3): Rᵀt
    corr_n = sigma_f**2 * np.sum(w_n, axis=1)[:, None, None] * np.eye(3)[None]
    corr_bn = sigma_f**2 * (w_n[:, None, :] @ rt)[:, 0]
    ata_c, atb_c = _eiv(ata_n, atb, corr_n, corr_bn)
    dof = np.maximum(1, 2 * used.astype(np.int64) - 3)
    p = _solve3(ata_c, atb_c)
    sm = max(sigma_m, 1e-9)
    aw, bw, ata = a_n, b_n, ata_n
    for _ in range(iterations):
        _, n2, u = _levers(rot, trans, p[:, None])
        w_par = 1.0 / sm
        w_perp = 1.0 / np.sqrt(sm**2 + sigma_f**2 * n2)
        # W = w_perp 1 + (w_par - w_perp) u uᵀ, applied without forming it
        gu = (w_par - w_perp)[..., None] * u
        aw = w_perp[..., None, None] * a + gu[..., :, None] * _vm(u, a)[..., None, :]
        bw = w_perp[..., None] * b + gu * row_dots(u, b)[..., None]
        ata, atb = normal(aw, bw)
        # the noise term of W = w_perp² 1 + (w_par² − w_perp²) u uᵀ: tr(W) 1 − W
        c_iso = mk * (w_perp**2 + w_par**2)
        c_u = mk * (w_par**2 - w_perp**2)
        corr, corr_b = _noise_terms(c_iso, c_u, u, rot, trans, rt, sigma_f)
        ata_c, atb_c = _eiv(ata, atb, corr, corr_b)
        try:
            p = _solve3(ata_c, atb_c)
        except np.linalg.LinAlgError:
            if strict:
                raise
            break
    r = _mv(a_n, p[:, None]) - b_n
    resid = np.sqrt(np.sum(r**2, axis=(1, 2)) / np.maximum(used, 1.0))
    ev = np.linalg.eigvalsh(ata_n)  # (B, 3), ascending
    cond = np.where(
        ev[:, -1] > 0,
        np.sqrt(np.maximum(ev[:, 0], 0.0) / np.where(ev[:, -1] > 0, ev[:, -1], 1.0)),
        0.0,
    )
    rw = _mv(aw, p[:, None]) - bw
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
        off = np.broadcast_to(np.asarray(offset, dtype=np.float64), (nb, 2))
        cov = cov + _offset_cov(p, rot, trans, a, aw, reg_inv, sigma_f, sm, off)
    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(cov).max(axis=1), 0.0))
    return Fit(p, resid, cond, sigma, cov, chi2, dof, vif)


def block_jackknife(
    force: F64,
    moment: F64,
    rot: F64,
    trans: F64,
    valid: NDArray[np.bool_],
    sigma_f: float,
    sigma_m: float,
    blocks: int = 6,
) -> F64:
    """The delete-a-block jackknife's covariance (R, 3, 3) of R candidates' points: each
    candidate's ``valid`` frames in ``blocks`` contiguous blocks, each left out in turn and
    the point fitted again as :func:`fit_points_full` fits it with one reweighting — least
    squares, then the frames weighed by the lever arm of that point (the replicates
    rerun the estimator: along near-parallel lines its reweighting moves the point more
    than the first fit's weights say). The replicates share each candidate's rows: each
    one's normal equations are sums of per-frame ``AᵀA``, ``Aᵀb`` (and ``Aᵀu`` for the
    reweighting) over the frames it keeps, never the weighted rows themselves.

    Parameters
    ----------
    force, moment : ndarray, shape (R, K, 3)
    rot, trans : ndarray, shapes (R, K, 3, 3) and (R, K, 3)
    valid : ndarray of bool, shape (R, K)
        The frames each candidate has (the others are padding), first.
    """
    nr, k = valid.shape
    used = valid.sum(axis=1)
    fn = np.sqrt(row_dots(force, force))
    m = valid.astype(np.float64)
    a = (-skew(force) @ rot) * m[..., None, None]  # (R, K, 3, 3)
    b = (moment - np.cross(trans, force)) * m[..., None]
    gram = (a.transpose(0, 1, 3, 2) @ a).reshape(nr, k, 9)  # AᵀA per frame
    ab = _vm(b, a)  # Aᵀb
    rt = _vm(trans, rot)  # Rᵀt
    edges = np.linspace(0, used, blocks + 1).round().T  # (R, blocks + 1)
    frame = np.arange(k)[None, None, :]
    keep = (frame < edges[:, :-1, None]) | (frame >= edges[:, 1:, None])  # (R, blocks, K)
    keep &= valid[:, None, :]
    kf = keep.astype(np.float64)
    eye = np.eye(3)
    # least squares, each frame by 1/|F|² (see fit_points_full)
    inv2 = 1.0 / fn**2
    w_n = m * 2.0 * inv2
    ata = (kf @ (gram * inv2[..., None])).reshape(nr, blocks, 3, 3)
    atb = kf @ (ab * inv2[..., None])
    corr = sigma_f**2 * (kf @ w_n[..., None])[..., None] * eye
    corr_b = sigma_f**2 * (kf @ (w_n[..., None] * rt))
    p = _solve_flat(ata, atb, corr, corr_b)  # (R, blocks, 3)
    # one reweighting
    sm = max(sigma_m, 1e-9)
    _, n2, u = _levers(rot[:, None], trans[:, None], p[:, :, None])  # (R, blocks, K, …)
    w_par2 = 1.0 / sm**2
    w_perp2 = 1.0 / (sm**2 + sigma_f**2 * n2)
    c_u = kf * (w_par2 - w_perp2)  # W² = w_perp² 1 + (w_par² − w_perp²) u uᵀ
    c_iso = kf * (w_perp2 + w_par2)
    h = _vm(u, a[:, None])  # Aᵀu
    ch = c_u[..., None] * h
    ata = ((kf * w_perp2) @ gram).reshape(nr, blocks, 3, 3) + ch.transpose(0, 1, 3, 2) @ h
    ub = row_dots(u, b[:, None])
    atb = (kf * w_perp2) @ ab + (ub[..., None, :] @ ch)[..., 0, :]
    corr, corr_b = _noise_terms(c_iso, c_u, u, rot[:, None], trans[:, None], rt[:, None], sigma_f)
    p = _solve_flat(ata, atb, corr, corr_b)
    dev = p - p.mean(axis=1, keepdims=True)
    out: F64 = (blocks - 1) / blocks * np.einsum("rji,rjk->rik", dev, dev)
    return out


def _levers(rot: F64, trans: F64, p: F64) -> tuple[F64, F64, F64]:
    """The body-frame point ``p`` in the sensor frame at each frame, ``P_k = R_k p + t_k``
    (shapes that broadcast: ``rot`` (…, 3, 3), ``trans`` and ``p`` (…, 3)): ``P_k``, its
    squared length and its unit direction — the lever arm the frame's weight depends on."""
    pk = _mv(rot, p) + trans
    n2 = row_dots(pk, pk)
    return pk, n2, pk / np.sqrt(np.maximum(n2, 1e-18))[..., None]


def _noise_terms(
    c_iso: F64, c_u: F64, u: F64, rot: F64, trans: F64, rt: F64, sigma_f: float
) -> tuple[F64, F64]:
    """The force noise's terms of weighted normal equations (:func:`_eiv`): with frame
    weights ``W_k² = w_⊥² 1 + (w_∥² − w_⊥²) u uᵀ``, ``c_iso = w_⊥² + w_∥²`` and ``c_u = w_∥²
    − w_⊥²`` (…, K) (zero for frames left out), ``corr = σ_f² Σ_k (c_iso 1 − c_u vvᵀ)``
    and ``corr_b = σ_f² Σ_k (c_iso Rᵀt − c_u (u·t) v)``, ``v = Rᵀu``: (…, 3, 3) and (…, 3).
    ``u`` (…, K, 3); ``rot``, ``trans`` and ``rt = Rᵀt`` broadcast against it."""
    v = _vm(u, rot)
    cv = c_u[..., None] * v
    corr = sigma_f**2 * (
        np.sum(c_iso, axis=-1)[..., None, None] * np.eye(3) - np.swapaxes(cv, -1, -2) @ v
    )
    ut = row_dots(u, trans)
    corr_b = sigma_f**2 * (
        (c_iso[..., None, :] @ rt)[..., 0, :] - (ut[..., None, :] @ cv)[..., 0, :]
    )
    return corr, corr_b


def _solve_flat(ata: F64, atb: F64, corr: F64, corr_b: F64) -> F64:
    """:func:`_eiv` and :func:`_solve3` on systems (R, J, 3, 3), (R, J, 3): (R, J, 3)."""
    nr, nj = atb.shape[:2]
    a_c, b_c = _eiv(
        ata.reshape(-1, 3, 3), atb.reshape(-1, 3), corr.reshape(-1, 3, 3), corr_b.reshape(-1, 3)
    )
    return _solve3(a_c, b_c).reshape(nr, nj, 3)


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
    noise, nor for a candidate with no noise to take off (σ_f 0, or every frame masked).
    Returns the corrected ``ata`` and ``atb``."""
    try:
        low = np.linalg.cholesky(corr)
        has = np.ones(len(corr), bool)
    except np.linalg.LinAlgError:  # a candidate with no noise to take off: the others'
        low, has = np.zeros_like(corr), np.zeros(len(corr), bool)
        for i, c in enumerate(corr):
            with contextlib.suppress(np.linalg.LinAlgError):
                low[i], has[i] = np.linalg.cholesky(c), True
        if not has.any():
            return ata, atb
    kappa = np.zeros(len(corr))
    li = np.linalg.inv(low[has])
    mu = np.linalg.eigvalsh(li @ ata[has] @ li.transpose(0, 2, 1))[:, 0]
    kappa[has] = np.clip(mu - 1.0, 0.0, 1.0)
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
    offset: F64,
) -> F64:
    """Covariance (B, 3, 3) of the point from a shared offset (δF, δM) of σ ``offset``
    (B, 2): the residual ``P_k × F_k − M_k`` moves by ``[P_k]× δF − δM`` in every frame,
    and the weighted fit by ``−(AᵀWA)⁻¹ AᵀW J δ``."""
    nb, k = a.shape[0], a.shape[1]
    pk, n2, u = _levers(rot, trans, p[:, None])
    w_par = 1.0 / sigma_m
    w_perp = 1.0 / np.sqrt(sigma_m**2 + sigma_f**2 * n2)
    jac = np.empty((nb, k, 3, 6))
    jac[..., :3] = skew(pk)
    jac[..., 3:] = -np.eye(3)
    gu = (w_par - w_perp)[..., None] * u
    jw = w_perp[..., None, None] * jac + gu[..., :, None] * _vm(u, jac)[..., None, :]
    g: F64 = -reg_inv @ (aw.reshape(nb, 3 * k, 3).transpose(0, 2, 1) @ jw.reshape(nb, 3 * k, 6))
    var = np.repeat(offset**2, 3, axis=1)  # (B, 6)
    out: F64 = np.einsum("bij,bj,bkj->bik", g, var, g)
    return out


def common_chi2(
    p: F64,
    rot: F64,
    trans: F64,
    force: F64,
    moment: F64,
    sigma_f: float,
    sigma_m: float,
    mask: NDArray[np.bool_] | None = None,
) -> F64:
    """χ² of every candidate's point under one weighting for all the candidates of a
    contact: each frame's moment residual ``P_k × F_k − M_k`` over the lever noise of the
    candidates' median distance from the sensor at that frame. The fits' own χ² weigh each
    candidate by its own point's lever, which favours points far from the sensor (larger
    noise, smaller χ²); compared under one weighting, bodies differ only in how well their
    lines meet.

    Parameters
    ----------
    p : ndarray, shape (E, B, 3)
        The points of E contacts' B candidates.
    rot, trans : ndarray, shapes (E, B, K, 3, 3) and (E, B, K, 3)
    force, moment : ndarray, shape (E, K, 3)
    mask : ndarray of bool, shape (E, K), optional
        The frames each contact has (the others are padding).

    Returns
    -------
    ndarray, shape (E, B)
    """
    pk = _mv(rot, p[:, :, None]) + trans  # (E, B, K, 3)
    r = np.cross(pk, force[:, None]) - moment[:, None]
    with warnings.catch_warnings():  # (a failed fit's NaN points: its χ² NaN)
        warnings.simplefilter("ignore", RuntimeWarning)
        n2 = np.nanmedian(row_dots(pk, pk), axis=1)  # (E, K)
    lever = sigma_m**2 + sigma_f**2 * n2
    r2 = row_dots(r, r) / lever[:, None]
    if mask is not None:
        r2 = r2 * mask[:, None, :]
    out: F64 = np.sum(r2, axis=2)
    return out


def fit_terms(fit: Fit, common: F64) -> F64:
    """How much worse each body's lines meet than the best's (B,), in units of the best
    fit's residual variance and frame correlation, under its own weighting and under the
    common one: a difference only one of them shows is the weighting's, not the data's, so
    a body pays the lesser of the two (∞ for a fit that failed)."""
    finite = np.isfinite(fit.chi2)
    terms = []
    for chi2 in (fit.chi2, common):
        c = np.where(finite, chi2, np.inf)
        best = int(np.argmin(c))
        unit = max(1.0, float(c[best]) / float(fit.dof[best])) * float(fit.vif[best])
        terms.append((c - c[best]) / unit)
    out: F64 = np.minimum(*terms)
    return out


JACKKNIFE_BLOCKS = 6
JACKKNIFE_TERM = 100.0  # bodies whose fit term is within this of the best get a jackknife


def with_jackknife(cov: F64, jack: F64) -> tuple[F64, F64]:
    """The fits' covariances (B, 3, 3) widened to their delete-a-block jackknife's ``jack``
    where that is larger (in the covariance's own metric, axis by axis): errors that
    persist from frame to frame — the slow part of the compensation's error, a timing
    offset on a moving robot — move the point along near-parallel lines more than white
    noise says, and leaving out contiguous blocks of frames shows it. Also returns by how
    much (B,): the largest growth of a variance, ≥ 1 — how much less the frames know than
    white noise says."""
    growth = np.ones(len(cov))
    out = cov.copy()
    fin = np.isfinite(cov).all(axis=(1, 2)) & np.isfinite(jack).all(axis=(1, 2))
    if not fin.any():
        return out, growth
    lam, vec = np.linalg.eigh(0.5 * (cov[fin] + cov[fin].transpose(0, 2, 1)))
    pos = lam[:, 0] > 0
    rows = np.flatnonzero(fin)[pos]
    lam, vec = lam[pos], vec[pos]
    root = vec * np.sqrt(lam)[:, None, :]  # cov = root rootᵀ
    inv_root = (vec / np.sqrt(lam)[:, None, :]).transpose(0, 2, 1)
    mu, v = np.linalg.eigh(inv_root @ jack[rows] @ inv_root.transpose(0, 2, 1))
    grown = (v * np.maximum(mu, 1.0)[:, None, :]) @ v.transpose(0, 2, 1)
    out[rows] = root @ grown @ root.transpose(0, 2, 1)
    growth[rows] = np.maximum(1.0, mu[:, -1])
    return out, growth


#: a contact's frames are padded to a multiple of this for a batch (their fit then depends on
#: nothing but their own frames: every batch it joins has the same shapes for it)
PAD_FRAMES = 32
#: candidate-frames in one batch (a fit's (rows, K, 3, 3) arrays then ~2.4 MB each, its
#: temporaries a few tens of MB; a jackknife's bodies × frames, each with six replicates'
#: (…, 3) arrays, as large)
BATCH_CELLS = 1 << 15


@dataclass(frozen=True)
class LineSet:
    """One contact's lines of action and its candidate bodies' poses.

    Attributes
    ----------
    force, moment : ndarray, shape (K, 3)
        External wrench of the frames used, sensor frame (N, N·m).
    rot, trans : ndarray, shapes (B, K, 3, 3) and (B, K, 3)
        ``sensor_T_body`` of each candidate body at those frames.
    offset : (float, float) or None
        σ per axis of the wrench offset the frames share (N, N·m).
    """

    force: F64
    moment: F64
    rot: F64
    trans: F64
    offset: tuple[float, float] | None = None

    @property
    def frames(self) -> int:
        return len(self.force)


class SetFit(NamedTuple):
    """:func:`fit_line_sets`' results for one contact's B candidates."""

    fit: Fit  # covariances widened by the jackknife, ``vif`` by its growth
    common: F64  # (B,): :func:`common_chi2`


def _padded(k: int) -> int:
    return max(PAD_FRAMES, -(-k // PAD_FRAMES) * PAD_FRAMES)


def _batches(items: Sequence[tuple[int, int]]) -> Iterator[list[int]]:
    """Indices of items ``(rows, frames)`` in batches of one padded frame count each, of at
    most :data:`BATCH_CELLS` rows × padded frames (or one item)."""
    groups: dict[int, list[int]] = {}
    for i, (_, k) in enumerate(items):
        groups.setdefault(_padded(k), []).append(i)
    for kp, idx in sorted(groups.items()):
        batch: list[int] = []
        cells = 0
        for i in idx:
            c = items[i][0] * kp
            if batch and cells + c > BATCH_CELLS:
                yield batch
                batch, cells = [], 0
            batch.append(i)
            cells += c
        yield batch


def _pad_frames(x: F64, kp: int, axis: int) -> F64:
    """``x`` with its frame axis ``axis`` extended to ``kp`` by repeating its first frame
    (finite values, which the mask takes out)."""
    k = x.shape[axis]
    if k == kp:
        return x
    reps = [1] * x.ndim
    reps[axis] = kp - k
    return np.concatenate((x, np.tile(np.take(x, [0], axis=axis), reps)), axis=axis)


@dataclass(frozen=True)
class _Padded:
    """A batch of E contacts' lines, padded to K frames: force, moment (E, K, 3); rot, trans
    (E, B, K, 3, 3) and (E, B, K, 3); valid (E, K)."""

    force: F64
    moment: F64
    rot: F64
    trans: F64
    valid: NDArray[np.bool_]

    @staticmethod
    def of(sets: Sequence[LineSet]) -> _Padded:
        kp = _padded(sets[0].frames)
        return _Padded(
            np.stack([_pad_frames(s.force, kp, 0) for s in sets]),
            np.stack([_pad_frames(s.moment, kp, 0) for s in sets]),
            np.stack([_pad_frames(s.rot, kp, 1) for s in sets]),
            np.stack([_pad_frames(s.trans, kp, 1) for s in sets]),
            np.arange(kp)[None, :] < np.array([s.frames for s in sets])[:, None],
        )


def _fit_batch(
    sets: Sequence[LineSet], sigma_f: float, sigma_m: float, prior_m: float, strict: bool
) -> list[tuple[Fit, F64]]:
    """Each set's :class:`Fit` and common χ² (B,), in one padded call."""
    x = _Padded.of(sets)
    e, nb, kp = x.rot.shape[:3]
    offset = None
    if any(s.offset is not None for s in sets):  # (a zero offset adds an exact zero)
        offset = np.repeat([s.offset or (0.0, 0.0) for s in sets], nb, axis=0)
    fit = fit_points_full(
        np.repeat(x.force, nb, axis=0),
        np.repeat(x.moment, nb, axis=0),
        x.rot.reshape(e * nb, kp, 3, 3),
        x.trans.reshape(e * nb, kp, 3),
        sigma_f,
        sigma_m,
        prior_m=prior_m,
        offset=offset,
        mask=np.repeat(x.valid, nb, axis=0),
        strict=strict,
    )
    common = common_chi2(
        fit.p.reshape(e, nb, 3),
        x.rot,
        x.trans,
        x.force,
        x.moment,
        sigma_f,
        max(sigma_m, 1e-9),
        x.valid,
    )
    return [(fit.rows(slice(i * nb, (i + 1) * nb)), common[i]) for i in range(e)]


def _jackknife_batch(
    sets: Sequence[LineSet],
    near: Sequence[NDArray[np.intp]],
    sigma_f: float,
    sigma_m: float,
    strict: bool,
) -> list[F64]:
    """:func:`block_jackknife` of each set's bodies ``near`` (len(near), 3, 3), all in one
    padded call; not ``strict``: NaN where a replicate cannot be solved."""
    x = _Padded.of(sets)
    rows = [nr.size for nr in near]
    try:
        jack = block_jackknife(
            np.repeat(x.force, rows, axis=0),
            np.repeat(x.moment, rows, axis=0),
            np.concatenate([x.rot[i, nr] for i, nr in enumerate(near)]),
            np.concatenate([x.trans[i, nr] for i, nr in enumerate(near)]),
            np.repeat(x.valid, rows, axis=0),
            sigma_f,
            sigma_m,
            JACKKNIFE_BLOCKS,
        )
    except np.linalg.LinAlgError:
        if strict:
            raise
        jack = np.full((sum(rows), 3, 3), np.nan)
    return np.split(jack, np.cumsum(rows)[:-1])


def _each_or_alone(batch_fn: Callable[[list[int], bool], list[T]], items: list[int]) -> list[T]:
    """``batch_fn(items, strict=True)``; where a system in it cannot be solved, each item
    on its own (``strict=False``: its failed candidates NaN, the others as in the batch)."""
    try:
        return batch_fn(items, True)
    except np.linalg.LinAlgError:
        return [batch_fn([it], False)[0] for it in items]


def fit_line_sets(
    sets: Sequence[LineSet], sigma_f: float, sigma_m: float, prior_m: float
) -> list[SetFit]:
    """Every contact's candidates fitted (:func:`fit_points_full`, with their offsets), their
    common χ², and the delete-a-block jackknife (:data:`JACKKNIFE_BLOCKS` contiguous blocks
    of frames, each left out in turn: :func:`block_jackknife`) for the bodies whose lines meet
    within :data:`JACKKNIFE_TERM` of the best's (:func:`fit_terms`), their covariances
    widened by it (:func:`with_jackknife`); none for a contact with fewer than three frames
    a block. Every set has the same candidates (B); the contacts go in batches of one
    padded frame count, and each one's result is what it would be alone."""
    n = len(sets)
    if n == 0:
        return []
    nb = sets[0].rot.shape[0]
    at: dict[int, tuple[Fit, F64]] = {}
    for batch in _batches([(nb, s.frames) for s in sets]):
        got = _each_or_alone(
            lambda it, st: _fit_batch([sets[i] for i in it], sigma_f, sigma_m, prior_m, st),
            batch,
        )
        at.update(zip(batch, got, strict=True))
    first = [at[i] for i in range(n)]
    # the jackknife for the bodies whose lines meet nearly as well as the best's (the
    # others' hypotheses weigh nothing)
    near = [
        np.flatnonzero(fit_terms(fit, common) <= JACKKNIFE_TERM)
        if s.frames >= 3 * JACKKNIFE_BLOCKS and np.isfinite(fit.chi2).any()
        else np.zeros(0, np.intp)
        for s, (fit, common) in zip(sets, first, strict=True)
    ]
    jack = [np.zeros((nb, 3, 3)) for _ in range(n)]
    todo = [i for i in range(n) if near[i].size]
    for batch in _batches([(near[i].size, sets[i].frames) for i in todo]):
        idx = [todo[j] for j in batch]
        jns = _each_or_alone(
            lambda it, st: _jackknife_batch(
                [sets[i] for i in it], [near[i] for i in it], sigma_f, sigma_m, st
            ),
            idx,
        )
        for i, jn in zip(idx, jns, strict=True):
            jack[i][near[i]] = jn
    out = []
    for (fit, common), jk in zip(first, jack, strict=True):
        cov, growth = with_jackknife(fit.cov, jk)
        out.append(SetFit(fit._replace(cov=cov, vif=fit.vif * growth), common))
    return out
