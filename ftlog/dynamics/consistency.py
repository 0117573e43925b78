"""Physically consistent inertial parameters through the pseudo-inertia matrix.

A body's parameters ``pi`` (see :mod:`ftlog.dynamics.regressor`) are physically consistent —
positive mass, inertia about the centre of mass positive definite and obeying the triangle
inequality — exactly when the 4×4 pseudo-inertia

    J = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(I) 1 − I   (I about the body origin)

is positive definite (Wensing, Kim & Slotine, 2017). Writing ``J = L Lᵀ`` with ``L`` lower
triangular and a positive, exponentiated diagonal (the log-Cholesky parametrization of
Rucker & Wensing, 2022) covers exactly the consistent bodies with ten unconstrained numbers,
so a least-squares fit over them cannot leave the consistent set.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["from_pseudo", "is_consistent", "nearest_consistent", "pseudo_inertia"]

F64 = NDArray[np.float64]

_TRIL = np.tril_indices(4)
_DIAG = np.array([k for k, (i, j) in enumerate(zip(*_TRIL, strict=True)) if i == j])


def pseudo_inertia(pi: F64) -> F64:
    """The pseudo-inertia (4, 4) of one body's parameters (10,)."""
    m, hx, hy, hz, xx, xy, yy, xz, yz, zz = (float(x) for x in pi)
    i_o = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    out = np.empty((4, 4))
    out[:3, :3] = 0.5 * np.trace(i_o) * np.eye(3) - i_o
    out[:3, 3] = out[3, :3] = (hx, hy, hz)
    out[3, 3] = m
    return out


def from_pseudo(j: F64) -> F64:
    """The parameters (10,) of a pseudo-inertia (4, 4)."""
    s = j[:3, :3]
    i_o = np.trace(s) * np.eye(3) - s
    return np.array(
        [
            j[3, 3],
            j[0, 3],
            j[1, 3],
            j[2, 3],
            i_o[0, 0],
            i_o[0, 1],
            i_o[1, 1],
            i_o[0, 2],
            i_o[1, 2],
            i_o[2, 2],
        ]
    )


def is_consistent(pi: F64, tol: float = 0.0) -> bool:
    """Whether one body's parameters (10,) are physically consistent (J ≻ ``tol``)."""
    return bool(np.linalg.eigvalsh(pseudo_inertia(pi)).min() > tol)


def _to_theta(pi: F64, floor: float) -> F64:
    """Log-Cholesky coordinates (10,) of ``pi``, lifted to ``J + floor·1`` if not positive."""
    j = pseudo_inertia(pi)
    w = np.linalg.eigvalsh(j).min()
    if w <= floor:
        j = j + (floor - w) * np.eye(4)
    lo = np.linalg.cholesky(j)
    th: F64 = np.array(lo[_TRIL], dtype=np.float64)
    th[_DIAG] = np.log(th[_DIAG])
    return th


def _pseudo_to_params(j: F64) -> F64:
    """Parameters (..., 10) of pseudo-inertias (..., 4, 4): linear in ``J``."""
    tr = j[..., 0, 0] + j[..., 1, 1] + j[..., 2, 2]
    return np.stack(
        (
            j[..., 3, 3],
            j[..., 0, 3],
            j[..., 1, 3],
            j[..., 2, 3],
            tr - j[..., 0, 0],
            -j[..., 0, 1],
            tr - j[..., 1, 1],
            -j[..., 0, 2],
            -j[..., 1, 2],
            tr - j[..., 2, 2],
        ),
        axis=-1,
    )


def _factor(th: F64) -> F64:
    """Lower-triangular factors (B, 4, 4) of log-Cholesky coordinates (B, 10)."""
    v = th.copy()
    v[:, _DIAG] = np.exp(v[:, _DIAG])
    lo = np.zeros((len(th), 4, 4))
    lo[:, _TRIL[0], _TRIL[1]] = v
    return lo


def _params_and_jac(th: F64) -> tuple[F64, F64]:
    """Parameters (B, 10) of coordinates (B, 10) and their Jacobian (B, 10, 10)."""
    lo = _factor(th)
    pi = _pseudo_to_params(lo @ lo.transpose(0, 2, 1))
    # dJ/dθ_k = E_k Lᵀ + L E_kᵀ, times exp(θ_k) on the diagonal
    e = np.zeros((10, 4, 4))
    e[np.arange(10), _TRIL[0], _TRIL[1]] = 1.0
    de = (
        e[None]
        * np.where(np.isin(np.arange(10), _DIAG), lo[:, _TRIL[0], _TRIL[1]], 1.0)[:, :, None, None]
    )
    dj = de @ lo.transpose(0, 2, 1)[:, None] + lo[:, None] @ de.transpose(0, 1, 3, 2)
    jac = _pseudo_to_params(dj).transpose(0, 2, 1)  # (B, 10 params, 10 coordinates)
    return pi, jac


def nearest_consistent(
    t_map: F64,
    beta: F64,
    info_sqrt: F64,
    pi0: F64,
    pi_scale: F64,
    weight: float = 1e-2,
    floor: float = 1e-9,
) -> F64:
    """Consistent parameters that reproduce identified base parameters, closest to nominal.

    Minimizes ``|info_sqrt (t_map pi − beta)|² + weight² |(pi − pi0) / pi_scale|²`` over
    consistent ``pi``: the first term is the data's (the base parameters' information
    matrix is ``info_sqrtᵀ info_sqrt``), the second keeps what the data does not determine
    at the nominal value.

    Parameters
    ----------
    t_map : ndarray, shape (P, 10 B)
        Base parameters from full ones.
    beta : ndarray, shape (P,)
        The identified base parameters.
    info_sqrt : ndarray, shape (P, P)
    pi0, pi_scale : ndarray, shape (10 B,)
        Nominal parameters and their prior scale.

    Returns
    -------
    ndarray, shape (10 B,)
    """
    from scipy.optimize import least_squares  # 0.3 s of import: only identification needs it

    nb = len(pi0) // 10
    inv_scale = weight / np.maximum(pi_scale, 1e-12)
    a = info_sqrt @ t_map
    target = info_sqrt @ beta

    def resid(x: F64) -> F64:
        pi = _params_and_jac(x.reshape(nb, 10))[0].ravel()
        return np.concatenate((a @ pi - target, inv_scale * (pi - pi0)))

    def jac(x: F64) -> F64:
        _, jb = _params_and_jac(x.reshape(nb, 10))
        full = np.zeros((10 * nb, 10 * nb))
        for b in range(nb):
            full[10 * b : 10 * b + 10, 10 * b : 10 * b + 10] = jb[b]
        return np.vstack((a @ full, inv_scale[:, None] * full))

    # start from the nominal body, or a tiny one where the nominal has no mass
    starts = []
    for b in range(nb):
        p = pi0[10 * b : 10 * b + 10].copy()
        if p[0] <= 0:
            p = np.array([1e-3, 0, 0, 0, 1e-7, 0, 1e-7, 0, 0, 1e-7])
        starts.append(_to_theta(p, floor))
    x0 = np.concatenate(starts)
    sol = least_squares(
        resid, x0, jac=jac, method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200
    )
    return _params_and_jac(sol.x.reshape(nb, 10))[0].ravel()
