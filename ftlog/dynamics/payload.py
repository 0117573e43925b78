"""The tool's mass and centre of mass from the session itself.

A sensor that carries only a rigid tool (no moving joint beyond it: a wrist sensor with a
probe or gripper body) reads the tool's weight in every pose the robot visits. What the
URDF leaves out (a tool it gives no mass, or the wrong one) shows in the collision-free
residual ``r = measured − predicted`` as the wrench of a point mass ``Δm`` with first moment
``Δh = Δm c`` (sensor frame), plus the sensor's bias and a linear drift:

    F = Δm F₁ + Σ_k Δh_k (F_{e_k} − F₁)       M = Δh × F₁

where ``F₁`` is the reading a unit mass at the sensor origin would add (its weight and
inertia in the sensor's own motion, ``m·(a − g)`` from the batch RNEA) and ``F_{e_k}`` that of
a unit mass one metre along axis k. The weight is told from the sensor's bias where the
sensor turns (force_torque_tools' calibration, from whatever poses the session visits), the
inertia where it accelerates: a tool that never turns is weighed by its moves (issue 35:
the flange only translating, 0.4–1.2 kg within 1 %); the rotational inertia of the tool is
not identified (a point mass). The fit is linear least squares on collision-free frames,
frames beyond 5 robust σ dropped and, with their neighbours, stretches of 0.25 s whose mean
residual steps beyond 5 robust σ of the stretches' means (a light push that lasts, which
the detection missed before the tool was known), weighted by the channels' noise, with a
covariance inflated by the residuals' integrated autocorrelation time.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.model import Body, RobotModel, build_model
from ftlog.dynamics.rnea import sensor_wrench

__all__ = [
    "MAX_FRAMES",
    "MIN_MASS_KG",
    "MIN_MOMENT_KGM",
    "SIGNIFICANT_Z",
    "STEP_Z",
    "STRETCH_S",
    "PayloadEstimate",
    "estimate_payload",
    "tool_only",
    "with_payload",
]

F64 = NDArray[np.float64]

MAX_FRAMES = 20_000
#: the change applied only when it is this many standard deviations from zero…
SIGNIFICANT_Z = 5.0
#: …and at least this large (kg; kg·m for the first moment)
MIN_MASS_KG = 0.02
MIN_MOMENT_KGM = 0.002


@dataclass(frozen=True)
class PayloadEstimate:
    """What the session says the sensor carries beyond the URDF.

    Attributes
    ----------
    mass_kg, mass_sigma_kg : float
        Total mass carried by the sensor (URDF + change) and its standard deviation.
    com_m, com_sigma_m : ndarray, shape (3,)
        Its centre of mass in the sensor frame and the standard deviation per axis.
    delta_mass_kg : float
        The change against the URDF.
    applied : bool
        The model now carries the estimate (significant and well conditioned).
    note : str
        One line for the report.
    """

    mass_kg: float
    mass_sigma_kg: float
    com_m: F64
    com_sigma_m: F64
    delta_mass_kg: float
    applied: bool
    note: str

    def payload_option(self, urdf_mass_kg: float) -> str | None:
        """The ``--payload MASS,CX,CY,CZ`` this amounts to, when the URDF gives no mass."""
        if urdf_mass_kg > 0 or self.mass_kg <= 0:
            return None
        c = self.com_m
        return f"{self.mass_kg:.4g},{c[0]:.4g},{c[1]:.4g},{c[2]:.4g}"


def tool_only(model: RobotModel) -> bool:
    """The sensor carries a rigid tool only (no moving joint beyond it)."""
    return not model.steps


def _columns(model: RobotModel, q: F64, dq: F64, ddq: F64) -> F64:
    """Regressor (n, 6, 4) of the residual on (Δm, Δh_x, Δh_y, Δh_z)."""
    base = sensor_wrench(model, q, dq, ddq)
    unit = []
    for c in (np.zeros(3), *np.eye(3)):
        pl = (1.0, float(c[0]), float(c[1]), float(c[2]))
        m1 = build_model(model.urdf, model.sensor, payload=pl, gravity_root=_g(model))
        unit.append(sensor_wrench(m1, q, dq, ddq) - base)
    f1 = unit[0][:, :3]
    y = np.zeros((len(q), 6, 4))
    y[:, :3, 0] = f1
    for k in range(3):
        y[:, :3, k + 1] = unit[k + 1][:, :3] - f1
        e = np.zeros(3)
        e[k] = 1.0
        y[:, 3:, k + 1] = np.cross(e, f1)
    return y


def _g(model: RobotModel) -> tuple[float, float, float]:
    g = model.gravity_root
    return float(g[0]), float(g[1]), float(g[2])


def _correlation_time(res: F64, max_lag: int = 400) -> float:
    """Integrated autocorrelation time of the residual columns (n, C), in samples: the
    factor by which correlated residuals inflate a least-squares covariance (median over
    the columns; the sum runs up to the first negative autocorrelation)."""
    n = len(res)
    if n < 20:
        return 1.0
    x = res - res.mean(axis=0)
    size = 1 << int(np.ceil(np.log2(2 * n)))
    spec = np.abs(np.fft.rfft(x, size, axis=0)) ** 2
    acf = np.fft.irfft(spec, size, axis=0)[: min(max_lag, n // 4)]
    acf = acf / np.maximum(acf[0], 1e-300)
    taus = []
    for c in range(acf.shape[1]):
        r = acf[1:, c]
        stop = np.flatnonzero(r <= 0)
        taus.append(1.0 + 2.0 * float(r[: stop[0] if stop.size else len(r)].sum()))
    return float(np.clip(np.median(taus), 1.0, 1e4))


#: the residual's means are compared over stretches of this long (s), and a stretch beyond
#: STEP_Z robust σ of them is left out with its neighbours
STRETCH_S = 0.25
STEP_Z = 5.0


def _stretches(t_ns: NDArray[np.int64]) -> NDArray[np.intp]:
    """The stretch of :data:`STRETCH_S` each stamp (n,) falls in, numbered from 0."""
    k = (t_ns - t_ns[0]) // max(1, round(STRETCH_S * 1e9))
    out: NDArray[np.intp] = np.unique(k, return_inverse=True)[1]
    return out


def _stepped(res: F64, stretch: NDArray[np.intp]) -> NDArray[np.bool_]:
    """Frames (n,) of the stretches whose mean residual (n, 6; weighted) lies beyond
    :data:`STEP_Z` robust σ of the stretches' means on some channel, with the stretches on
    either side: a residual that steps on and off for a while is a contact, not the tool
    (robust while contacts fill fewer than half the stretches)."""
    m = int(stretch.max()) + 1
    if m < 8:
        return np.zeros(len(res), bool)
    count = np.bincount(stretch, minlength=m).astype(float)
    sums: F64 = np.stack([np.bincount(stretch, res[:, c], m) for c in range(6)], axis=1)
    means = sums / np.maximum(count, 1.0)[:, None]
    full = count > 0
    dev = np.abs(means - np.median(means[full], axis=0))
    scale = 1.4826 * np.median(dev[full], axis=0)
    out = (dev > STEP_Z * np.maximum(scale, 1e-12)).any(axis=1) & full
    out = out | np.r_[out[1:], False] | np.r_[False, out[:-1]]
    return out[stretch]  # type: ignore[no-any-return]


def estimate_payload(
    model: RobotModel,
    t_ns: NDArray[np.int64],
    q: F64,
    dq: F64,
    ddq: F64,
    residual: F64,
    free: NDArray[np.bool_],
    sigma: tuple[float, float],
) -> PayloadEstimate | None:
    """Fit the tool's mass change and first moment on the ``free`` frames (N,) of the
    ``residual`` (N, 6) = measured − predicted (before any tare), with a bias and a linear
    drift; ``sigma`` the force and moment noise per axis. None when the sensor carries
    moving joints (not a tool alone) or too few frames are free."""
    if not tool_only(model):
        return None
    idx = np.flatnonzero(free)
    if idx.size < 200:
        return None
    idx = idx[:: max(1, -(-idx.size // MAX_FRAMES))]
    y = _columns(model, q[idx], dq[idx], ddq[idx])
    n = len(idx)
    tau = (t_ns[idx] - t_ns[0]) / max(float(t_ns[-1] - t_ns[0]), 1.0) * 2.0 - 1.0
    # unknowns: Δm, Δh (3), bias (6), drift (6)
    x = np.zeros((n, 6, 16))
    x[:, :, :4] = y
    x[:, :, 4:10] = np.eye(6)[None]
    x[:, :, 10:16] = np.eye(6)[None] * tau[:, None, None]
    w = 1.0 / np.array([max(sigma[0], 1e-6)] * 3 + [max(sigma[1], 1e-7)] * 3)
    a = (x * w[None, :, None]).reshape(n * 6, 16)
    b = (residual[idx] * w[None]).reshape(n * 6)
    keep = np.ones(n * 6, bool)
    stretch = _stretches(t_ns[idx])
    for _ in range(5):  # least squares, then without the frames beyond 5 robust σ, and the
        coef, *_ = np.linalg.lstsq(a[keep], b[keep], rcond=None)  # stretches whose mean is
        res = (b - a @ coef).reshape(n, 6)  # (contacts the detection missed: a light push
        scale = 1.4826 * np.median(np.abs(res), axis=0)  # that lasts is under the frames'
        bad = (np.abs(res) > 5 * np.maximum(scale, 1e-12)).any(axis=1)  # 5σ but steps its
        bad |= _stepped(res, stretch)  # stretches' means)
        new = np.repeat(~bad, 6)
        if (new == keep).all():
            break
        keep = new
    ata_inv = np.linalg.pinv(a[keep].T @ a[keep])
    res_k = res[~bad]
    s2 = float(np.mean(res_k**2))
    cov = ata_inv[:4, :4] * s2 * _correlation_time(res_k)
    dm, dh = float(coef[0]), coef[1:4]
    sd = np.sqrt(np.diag(cov))
    b0 = model.bodies[0]
    m_tot = b0.mass + dm
    h_tot = b0.mass * b0.com + dh
    com = h_tot / m_tot if m_tot > 1e-6 else np.zeros(3)
    # σ of the centre of mass from that of (m, h) to first order
    jac = np.zeros((3, 4))
    if m_tot > 1e-6:
        jac[:, 0] = -h_tot / m_tot**2
        jac[:, 1:] = np.eye(3) / m_tot
    com_sd = np.sqrt(np.diag(jac @ cov @ jac.T))
    cond = float(np.linalg.cond(a[:, :10]))
    significant = (abs(dm) > SIGNIFICANT_Z * sd[0] and abs(dm) > MIN_MASS_KG) or bool(
        np.any((np.abs(dh) > SIGNIFICANT_Z * sd[1:]) & (np.abs(dh) > MIN_MOMENT_KGM))
    )
    conditioned = sd[0] < 0.1 * max(m_tot, 0.05) and cond < 1e6
    applied = significant and conditioned and m_tot > 0
    if applied:
        note = (
            f"the tool's mass from the session: {m_tot:.4g} ± {sd[0]:.2g} kg (URDF "
            f"{b0.mass:.4g} kg), centre of mass ({', '.join(f'{v:.4g}' for v in com)}) m "
            f"± ({', '.join(f'{v:.1g}' for v in com_sd)}) in the sensor frame; used"
        )
    elif not conditioned:
        note = (
            "the tool's mass cannot be told from the sensor's bias: the sensor turns too "
            f"little in this session (mass σ {sd[0]:.2g} kg); the URDF's is kept"
        )
    else:
        note = (
            f"the tool's mass agrees with the URDF's ({b0.mass:.4g} kg; change "
            f"{dm:+.2g} ± {sd[0]:.2g} kg)"
        )
    return PayloadEstimate(m_tot, float(sd[0]), com, com_sd, dm, applied, note)


def with_payload(model: RobotModel, est: PayloadEstimate) -> RobotModel:
    """``model`` with the body fixed below the sensor replaced by the estimate (its
    rotational inertia kept)."""
    b0 = model.bodies[0]
    body = Body(b0.frame, est.mass_kg, est.com_m.copy(), b0.inertia, b0.body_T_link)
    return replace(model, bodies=[body, *model.bodies[1:]])
