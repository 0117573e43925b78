"""Identification of base inertial parameters with the sensor's bias and linear drift.

The reading is ``y = Y(q, dq, ddq) pi + b + d τ + noise`` (Eqs. 31–33 rearranged: linear in
the inertial parameters ``pi``, see :mod:`ftlog.dynamics.regressor`), with one bias ``b``
(6,) and drift ``d`` (6,) per session and ``τ`` the session's time scaled to [-1, 1]. Not
every parameter shows in the reading: :func:`base_structure` finds, from random states,
the independent columns (the *base parameters* ``beta = T pi``, the others regrouped into
them; the weight of links rigidly fixed below a base sensor regroups into the bias).
:func:`solve` fits them by weighted least squares on the frames it is given, regularized
by a weak prior at the nominal values (so that a direction the motion does not excite stays
nominal instead of fitting noise), with per-channel noise re-estimated from the residuals,
outliers rejected, and a covariance robust to correlated residuals (a sandwich over blocks
of consecutive frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.regressor import N_PARAMS, PARAM_NAMES, model_params, regressor

__all__ = [
    "CHANNELS",
    "Fit",
    "SessionData",
    "Structure",
    "base_structure",
    "body_names",
    "prior_scale",
    "solve",
]

F64 = NDArray[np.float64]
CHANNELS = ("fx", "fy", "fz", "mx", "my", "mz")


@dataclass(frozen=True)
class Structure:
    """Which combinations of the parameters the sensor sees.

    Attributes
    ----------
    t_map : ndarray, shape (P, 10 B)
        ``beta = t_map @ pi`` for the P base parameters that are not regrouped into the bias.
    columns : ndarray of int, shape (P,)
        The regressor column that carries each base parameter.
    names : list of str
        ``<body frame>.<parameter>``, with ``(+k)`` when k other parameters regroup into it.
    bias_map : ndarray, shape (6, 10 B)
        What of ``pi`` regroups into the bias (the weight of bodies that never move).
    """

    t_map: F64
    columns: NDArray[np.intp]
    names: list[str]
    bias_map: F64


def body_names(model: RobotModel) -> list[str]:
    """A name per body: its frame link, and ``(fixed)`` for what is rigid below the sensor."""
    return [f"{b.frame} (fixed)" if k == 0 else b.frame for k, b in enumerate(model.bodies)]


def _random_states(model: RobotModel, n: int, rng: np.random.Generator) -> tuple[F64, F64, F64]:
    nj = model.n_joints
    q = rng.uniform(-np.pi, np.pi, (n, nj))
    for i, jn in enumerate(model.joint_names):
        j = model.urdf.joints[jn]
        if j.type == "prismatic":
            lo, hi = (j.lower, j.upper) if j.upper > j.lower else (-0.1, 0.1)
            q[:, i] = rng.uniform(lo, hi, n)
    return q, rng.normal(0.0, 2.0, (n, nj)), rng.normal(0.0, 5.0, (n, nj))


def base_structure(model: RobotModel, n_states: int = 64, seed: int = 0) -> Structure:
    """The base parameters of ``model`` (numerically, from random states: QR of the regressor
    with the six bias columns first, so that what the bias can absorb goes into it)."""
    rng = np.random.default_rng(seed)
    y = regressor(model, *_random_states(model, n_states, rng)).reshape(
        -1, N_PARAMS * len(model.bodies)
    )
    a = np.hstack((np.tile(np.eye(6), (n_states, 1)), y))
    norms = np.linalg.norm(a, axis=0)
    live = norms > 1e-12 * max(float(norms.max()), 1.0)
    scaled = np.where(live, a / np.where(live, norms, 1.0), 0.0)
    r = np.linalg.qr(scaled, mode="r")
    diag = np.abs(np.diag(r))
    indep = np.flatnonzero(live & (diag > 1e-8))
    dep = np.setdiff1d(np.arange(a.shape[1]), indep)
    k = np.linalg.lstsq(a[:, indep], a[:, dep], rcond=None)[0]
    k[np.abs(k) < 1e-9] = 0.0
    full = np.zeros((len(indep), a.shape[1]))
    full[np.arange(len(indep)), indep] = 1.0
    full[:, dep] = k
    bias_rows = indep < 6
    t_map = full[~bias_rows, 6:]
    cols = indep[~bias_rows] - 6
    names_b = body_names(model)
    names = []
    for row, c in zip(t_map, cols, strict=True):
        extra = int(np.count_nonzero(row)) - 1
        nm = f"{names_b[c // N_PARAMS]}.{PARAM_NAMES[c % N_PARAMS]}"
        names.append(nm + (f" (+{extra})" if extra else ""))
    bias_map = np.zeros((6, a.shape[1] - 6))
    bias_map[indep[bias_rows]] = full[bias_rows, 6:]
    return Structure(t_map, cols.astype(np.intp), names, bias_map)


def prior_scale(model: RobotModel, mass_rel: float = 0.1, com_m: float = 0.01) -> F64:
    """Prior standard deviation (10 B,) of each parameter around its nominal value.

    Mass: ``mass_rel`` of the nominal (at least 20 g); first moment: the mass's share plus
    ``com_m`` of centre-of-mass shift; inertia about the origin: 20 % of the mean of its
    diagonal plus what the mass and centre-of-mass errors move it by.
    """
    pi0 = model_params(model)
    out = np.empty_like(pi0)
    for b in range(len(model.bodies)):
        p = pi0[N_PARAMS * b : N_PARAMS * (b + 1)]
        m = max(float(p[0]), 0.0)
        c = np.asarray(p[1:4]) / m if m > 0 else np.zeros(3)
        sm = max(mass_rel * m, 0.02)
        sh = np.sqrt((sm * np.abs(c)) ** 2 + (max(m, 0.02) * com_m) ** 2)
        diag = np.array([p[4], p[6], p[9]])
        si = (
            0.2 * max(float(diag.mean()), 0.0)
            + sm * float(c @ c)
            + 2 * max(m, 0.02) * com_m * float(np.linalg.norm(c))
            + 1e-5
        )
        out[N_PARAMS * b : N_PARAMS * (b + 1)] = [sm, *sh, si, si, si, si, si, si]
    return out


@dataclass
class SessionData:
    """The frames of one session used for identification.

    Attributes
    ----------
    t_s : ndarray, shape (N,)
        Time since the session's first frame, s.
    duration_s : float
        The session's span (for the drift's time scale).
    q, dq, ddq : ndarray, shape (N, J)
    wrench : ndarray, shape (N, 6)
        Measured, sensor frame.
    """

    t_s: F64
    duration_s: float
    q: F64
    dq: F64
    ddq: F64
    wrench: F64
    tau: F64 = field(init=False)
    basis: F64 = field(init=False)  # (N, 6, P) base-parameter columns

    def prepare(self, model: RobotModel, structure: Structure) -> None:
        half = max(self.duration_s / 2.0, 1e-9)
        self.tau = (self.t_s - half) / half
        y = regressor(model, self.q, self.dq, self.ddq)
        self.basis = np.ascontiguousarray(y[:, :, structure.columns])


@dataclass
class Fit:
    """The result of :func:`solve`.

    Attributes
    ----------
    beta, beta_sigma, beta_prior, beta_prior_sigma : ndarray, shape (P,)
        Identified base parameters, their standard uncertainty, and the nominal values and
        prior scale they were regularized towards.
    excited : ndarray of bool, shape (P,)
        The data, not the prior, determined the parameter (posterior σ below half the
        prior's).
    bias, drift : ndarray, shape (S, 6)
        Per session: bias at the session's midpoint, and drift per second.
    sigma : ndarray, shape (6,)
        Residual noise per channel (N, N·m).
    info : ndarray, shape (P, P)
        Information matrix of the base parameters (bias and drift profiled out).
    prior_info : ndarray, shape (P, P)
        The prior's information matrix of the base parameters.
    condition : float
        Condition number of the column-scaled data information (base parameters, bias,
        drift).
    n_frames : int
        Frames used (after outliers).
    """

    beta: F64
    beta_sigma: F64
    beta_prior: F64
    beta_prior_sigma: F64
    excited: NDArray[np.bool_]
    bias: F64
    drift: F64
    sigma: F64
    info: F64
    prior_info: F64
    condition: float
    n_frames: int


def _design(s: SessionData, idx: NDArray[np.intp], k: int, n_sess: int) -> F64:
    """Design rows (n, 6, P + 12 S) for frames ``idx`` of session ``k``."""
    n, p = len(idx), s.basis.shape[2]
    a = np.zeros((n, 6, p + 12 * n_sess))
    a[:, :, :p] = s.basis[idx]
    eye = np.arange(6)
    a[:, eye, p + 12 * k + eye] = 1.0
    a[:, eye, p + 12 * k + 6 + eye] = s.tau[idx, None]
    return a


def solve(
    sessions: list[SessionData],
    masks: list[NDArray[np.bool_]],
    structure: Structure,
    pi0: F64,
    pi_scale: F64,
    block_s: float = 0.2,
    reject: float = 5.0,
) -> Fit:
    """Weighted, regularized least squares of base parameters, bias and drift.

    Parameters
    ----------
    sessions : list of SessionData
        Prepared (:meth:`SessionData.prepare`).
    masks : list of ndarray of bool, shape (N_s,)
        The frames to use (collision-free, valid).
    structure : Structure
    pi0, pi_scale : ndarray, shape (10 B,)
        Nominal parameters and their prior scale.
    block_s : float
        Length of the blocks of consecutive frames whose residuals may be correlated (the
        covariance's sandwich).
    reject : float
        Frames with a residual beyond ``reject`` σ on any channel are dropped (twice).
    """
    p = len(structure.columns)
    n_sess = len(sessions)
    nu = p + 12 * n_sess
    beta0 = structure.t_map @ pi0
    prior_cov = (structure.t_map * pi_scale**2) @ structure.t_map.T
    prior_info = np.zeros((nu, nu))
    prior_info[:p, :p] = np.linalg.inv(prior_cov)
    prior_info[p:, p:] = 1e-12 * np.eye(12 * n_sess)  # bias and drift: flat
    prior_mean = np.zeros(nu)
    prior_mean[:p] = beta0
    idxs = [np.flatnonzero(m) for m in masks]
    designs = [
        _design(s, i, k, n_sess) for k, (s, i) in enumerate(zip(sessions, idxs, strict=True))
    ]
    ys = [s.wrench[i] for s, i in zip(sessions, idxs, strict=True)]
    keep = [np.ones(len(i), bool) for i in idxs]
    sigma = np.array([1.0, 1.0, 1.0, 0.05, 0.05, 0.05])
    theta: F64 = prior_mean.copy()
    h = np.zeros((nu, nu))
    for it in range(4):
        w2 = 1.0 / sigma**2
        h = np.zeros((nu, nu))
        g = np.zeros(nu)
        for a, y, kp in zip(designs, ys, keep, strict=True):
            a2 = a.reshape(-1, nu)
            aw = a2 * (np.outer(kp, w2).ravel())[:, None]
            h += aw.T @ a2
            g += aw.T @ y.ravel()
        theta = np.asarray(np.linalg.solve(h + prior_info, g + prior_info @ prior_mean), np.float64)
        res = [
            y - (a.reshape(-1, nu) @ theta).reshape(y.shape)
            for a, y in zip(designs, ys, strict=True)
        ]
        allr = np.concatenate([r[kp] for r, kp in zip(res, keep, strict=True)])
        sigma = np.maximum(1.4826 * np.median(np.abs(allr - np.median(allr, 0)), 0), 1e-9)
        if it < 2:
            keep = [np.all(np.abs(r) <= reject * sigma, axis=1) for r in res]
    # covariance: sandwich over blocks of consecutive frames
    w2 = 1.0 / sigma**2
    meat = np.zeros((nu, nu))
    for s, i, a, r, kp in zip(sessions, idxs, designs, res, keep, strict=True):
        blk = np.floor(s.t_s[i][kp] / block_s).astype(np.int64)
        ak, rk = a[kp], r[kp] * w2[None, :]
        score = np.einsum("nci,nc->ni", ak, rk)
        _, inv = np.unique(blk, return_inverse=True)
        sums = np.zeros((int(inv.max()) + 1 if inv.size else 0, nu))
        np.add.at(sums, inv, score)
        meat += sums.T @ sums
    post = np.linalg.inv(h + prior_info)
    cov = post @ (meat + prior_info) @ post
    # data information of the base parameters with bias and drift profiled out
    hpp, hpn, hnn = h[:p, :p], h[:p, p:], h[p:, p:]
    info = hpp - hpn @ np.linalg.solve(hnn + 1e-12 * np.eye(len(hnn)), hpn.T)
    d = np.sqrt(np.maximum(np.diag(h), 1e-300))
    ev = np.linalg.eigvalsh(h / np.outer(d, d))
    cond = float(ev.max() / max(ev.min(), 1e-300))
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    prior_sig = np.sqrt(np.diag(prior_cov))
    tspan = np.array([max(s.duration_s / 2.0, 1e-9) for s in sessions])
    bias = theta[p:].reshape(n_sess, 12)[:, :6]
    drift = theta[p:].reshape(n_sess, 12)[:, 6:] / tspan[:, None]
    return Fit(
        theta[:p],
        sig[:p],
        beta0,
        prior_sig,
        sig[:p] < 0.5 * prior_sig,
        bias,
        drift,
        sigma,
        info,
        prior_info[:p, :p],
        cond,
        int(sum(int(k.sum()) for k in keep)),
    )
