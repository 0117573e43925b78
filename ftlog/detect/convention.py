"""The wrench's sign convention and units, from the readings against the robot's predicted load.

ftlog reads a wrench as the one the robot exerts on the sensor, in N and N·m. Drivers differ:
some report the reaction (the sensor's wrench on the robot: every sign reversed), some
report moments in N·mm (or forces in mN). Taken as they are, such readings leave the robot's
own load in the residual, and every contact comes out wrong. As the robot moves, the load
its model predicts changes along each axis; the readings follow those changes with a slope
of 1 when the convention and units are ftlog's, of −1 when reversed, of 1000 for N·mm. The
slope is fitted per axis (the readings' slow bias taken out by centring), and a convention
is taken only when every axis the motion excites agrees with it.

A sensor mounted turned against its URDF frame (an adapter plate) reads the load turned: the
rotation that best maps the prediction's changes onto the readings' is fitted too
(:func:`fit_mount`) and said, for the URDF to be mended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.events import robust_sigma, thin
from ftlog.rows import finite_rows

__all__ = [
    "CANDIDATES",
    "EXCITED",
    "MAX_ROWS",
    "MOUNT_GAIN",
    "MOUNT_LAG_S",
    "MOUNT_MIN_DEG",
    "SPREAD",
    "MountFit",
    "WrenchScale",
    "ambiguity_warning",
    "describe",
    "fit_convention",
    "fit_mount",
    "mount_warning",
    "usable",
]

F64 = NDArray[np.float64]

#: the factors a reading may carry against ftlog's convention: its sign, and a unit a
#: thousand times too small (mN, N·mm) or too large (kN, kN·m)
CANDIDATES = (1.0, -1.0, 1e3, -1e3, 1e-3, -1e-3)
#: how far an axis' slope may stray from its factor (a URDF's masses a third off)
SPREAD = 1.5
#: an axis tells when the predicted load's changes exceed the readings' scatter about the fit
#: this many times (a still robot's, a massless tool's, tell nothing)
EXCITED = 5.0
MAX_ROWS = 20_000


@dataclass(frozen=True)
class WrenchScale:
    """The factors the recorded force and moment were multiplied by (1.0: as recorded), the
    slopes fitted (NaN where the motion did not tell), and how they were decided."""

    force: float = 1.0
    moment: float = 1.0
    slope_force: float = float("nan")
    slope_moment: float = float("nan")
    source: str = "as recorded"  # "as recorded", "given", "estimated"
    #: the axes the motion did not excite where the others read reversed: a reaction and
    #: half a turn about them cannot be told apart (nothing applied; a warning)
    ambiguous: str = ""

    @property
    def applied(self) -> bool:
        return self.force != 1.0 or self.moment != 1.0

    @property
    def slopes(self) -> str:
        """The fitted slopes, for the report and the warnings."""
        return (
            f"slopes against the predicted load: force {self.slope_force:.3g}, moment "
            f"{self.slope_moment:.3g}"
        )

    def summary(self) -> str:
        """One line for report.md."""
        slopes = self.slopes
        told = np.isfinite(self.slope_force) and np.isfinite(self.slope_moment)
        if self.source == "given":
            return f"forces ×{self.force:g}, moments ×{self.moment:g} (--wrench-scale)"
        if not self.applied:
            return "as recorded (the robot's wrench on the sensor, N and N·m" + (
                f"; {slopes})" if told else "; the motion did not show it)"
            )
        what = []
        if self.force < 0 and self.moment < 0:
            what.append("sign reversed")
        for name, k in (("forces", abs(self.force)), ("moments", abs(self.moment))):
            if k != 1.0:
                what.append(f"{name} ×{k:g}")
        return ", ".join(what) + f" (estimated; {slopes})"


def usable(wrench: F64, pred: F64, valid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The rows (N,) of ``valid`` whose recorded and predicted wrench (N, 6) are finite, for
    :func:`fit_convention` and :func:`fit_mount`."""
    out: NDArray[np.bool_] = valid & finite_rows(wrench) & finite_rows(pred)
    return out


def _block_factor(w: F64, p: F64) -> tuple[float | None, float, NDArray[np.bool_]]:
    """The factor ``c`` of CANDIDATES with ``w ≈ c p`` on every excited axis of ``w``, ``p``
    (K, 3), centred, the pooled slope (NaN, None when no axis is excited or they
    disagree), and which axes are excited (3,)."""
    pp = np.sum(p * p, axis=0)
    slopes = np.sum(w * p, axis=0) / np.where(pp > 0, pp, 1.0)
    scatter = robust_sigma(w - slopes * p)
    # the fitted changes (the readings' units) against the readings' scatter about them
    change = np.abs(slopes) * np.sqrt(pp / len(p))
    excited = (pp > 0) & (change >= EXCITED * np.maximum(scatter, 1e-12))
    if not excited.any():
        return None, float("nan"), excited
    pooled = float(np.sum((w * p)[:, excited]) / np.sum(pp[excited]))
    if pooled == 0.0:
        return None, pooled, excited
    c = min(CANDIDATES, key=lambda k: abs(np.log(abs(pooled / k))) if pooled * k > 0 else np.inf)
    agree = all(s * c > 0 and abs(np.log(s / c)) <= np.log(SPREAD) for s in slopes[excited])
    return (c if agree else None), pooled, excited


def fit_convention(wrench: F64, pred: F64, valid: NDArray[np.bool_]) -> WrenchScale:
    """The recorded wrench's convention against the predicted load.

    Parameters
    ----------
    wrench, pred : ndarray, shape (N, 6)
        Recorded and predicted wrench, sensor frame.
    valid : ndarray, shape (N,)
        The rows to use: both finite (:func:`usable`).

    Returns
    -------
    WrenchScale
        The factors that bring the recording to ftlog's convention (their inverse of the
        fitted one: ``force`` −1 for a reversed reading, ``moment`` 1e-3 for N·mm); 1.0 each
        unless both the force's and the moment's axes agree on a convention with one sign
        (a reaction reverses both; a sensor frame turned half a turn reverses some axes
        only, which :func:`fit_mount`'s warning names instead), and, for a reversal, the
        motion excites every direction in one of them (half a turn about an axis it does
        not excite reverses the others alike).
    """
    rows = thin(np.flatnonzero(valid), MAX_ROWS)
    if len(rows) < 100:
        return WrenchScale()
    w = wrench[rows] - wrench[rows].mean(axis=0)
    p = pred[rows] - pred[rows].mean(axis=0)
    cf, sf, ef = _block_factor(w[:, :3], p[:, :3])
    cm, sm, em = _block_factor(w[:, 3:], p[:, 3:])
    if cf is None or cm is None or cf * cm < 0 or (cf == 1.0 and cm == 1.0):
        return WrenchScale(slope_force=sf, slope_moment=sm)
    if cf < 0 and not (ef | em).all():  # a reversal, or half a turn about an unseen axis?
        unseen = "".join(a for a, e in zip("xyz", ef | em, strict=True) if not e)
        return WrenchScale(slope_force=sf, slope_moment=sm, ambiguous=unseen)
    return WrenchScale(1.0 / cf, 1.0 / cm, sf, sm, "estimated")


def ambiguity_warning(scale: WrenchScale) -> str | None:
    """The warning for readings reversed on every axis the motion excites, where a
    reaction and half a turn about the others read alike."""
    if not scale.ambiguous:
        return None
    about = " and ".join(scale.ambiguous)
    return (
        f"the wrench reads the reverse of the robot's load on the axes the motion excites "
        f"({scale.slopes}) and the motion does not excite {about}: either the sensor "
        f"reports the reaction (--wrench-scale=-1,-1) or it is turned half a turn about {about} "
        "against the "
        "URDF's frame (turn the sensor's joint); taken as recorded"
    )


def describe(scale: WrenchScale) -> str:
    """What was done to readings whose convention was estimated, for a warning."""
    parts = []
    if scale.force < 0 and scale.moment < 0:
        parts.append(
            "the wrench reads the reverse of the robot's load (the sensor's wrench on the "
            "robot, not the robot's on the sensor): its sign reversed"
        )
    for what, k in (("forces", abs(scale.force)), ("moments", abs(scale.moment))):
        if k == 1e-3:
            unit = "mN" if what == "forces" else "N·mm"
            parts.append(f"the wrench's {what} read as if in {unit}: divided by 1000")
        elif k == 1e3:
            unit = "kN" if what == "forces" else "kN·m"
            parts.append(f"the wrench's {what} read as if in {unit}: multiplied by 1000")
    return (
        "; ".join(parts)
        + f" ({scale.slopes})"
        + f"; --wrench-scale={scale.force:g},{scale.moment:g} says so, 1,1 takes it as recorded"
    )


#: the span of the changes the turn is fitted on, s
MOUNT_LAG_S = 0.5
#: a mount turned by less than this against its URDF frame is not said, degrees
MOUNT_MIN_DEG = 5.0
#: said when the turned prediction leaves at most this share of the unturned one's residual
MOUNT_GAIN = 0.5


@dataclass(frozen=True)
class MountFit:
    """The rotation ``R`` (3, 3) with which the readings follow the predicted load
    (``wrench ≈ R · pred`` in both force and moment, centred), its angle (degrees), axis
    (sensor frame) and the median residuals (in units of the readings' noise) with it and
    without it."""

    rotation: F64
    angle_deg: float
    axis: F64
    residual: float
    unturned: float


def fit_mount(
    t_ns: NDArray[np.int64], wrench: F64, pred: F64, valid: NDArray[np.bool_]
) -> MountFit | None:
    """The readings' turn against the URDF's sensor frame: the rotation that best maps the
    predicted load's changes over :data:`MOUNT_LAG_S` onto the readings' (Kabsch; changes,
    so that the sensor's bias and its drift drop out; force and moment each in units of
    the readings' white noise, from neighbouring frames), with the residuals. None when the
    motion does not excite two directions (the turn about the one it excites cannot be
    told) or there is too little.

    Parameters
    ----------
    t_ns : ndarray, shape (N,)
    wrench, pred : ndarray, shape (N, 6)
        Recorded and predicted wrench, sensor frame; ``valid`` (N,) the rows to use, both
        finite (:func:`usable`).
    """
    ok = np.flatnonzero(valid)
    if len(ok) < 200:
        return None
    t = t_ns[ok]
    later = np.searchsorted(t, t + int(MOUNT_LAG_S * 1e9))
    pair = np.flatnonzero(later < len(t))
    pair = pair[t[later[pair]] - t[pair] < int(1.5 * MOUNT_LAG_S * 1e9)]  # no gap between
    pair = thin(pair, MAX_ROWS)
    if len(pair) < 100:
        return None
    a, b = ok[pair], ok[later[pair]]
    w, p = wrench[b] - wrench[a], pred[b] - pred[a]
    step = ok[:-1][np.diff(ok) == 1]  # neighbouring frames: the white noise
    step = thin(step, MAX_ROWS)
    xs, ys = [], []
    for sl in (slice(0, 3), slice(3, 6)):  # each block in units of the readings' noise
        unit = float(np.mean(robust_sigma(wrench[step + 1, sl] - wrench[step, sl])))
        if unit > 0:
            xs.append(p[:, sl] / unit)
            ys.append(w[:, sl] / unit)
    if not xs:
        return None
    x, y = np.vstack(xs), np.vstack(ys)
    spread = np.linalg.svd(x, compute_uv=False)
    if not spread[1] >= 0.1 * spread[0] > 0:  # (a massless tool predicts no load at all)
        return None
    u, _, vt = np.linalg.svd(x.T @ y)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T  # y ≈ x Rᵀ
    xr = x @ r.T
    k = float(np.sum(xr * y) / np.sum(xr * xr))
    k0 = float(np.sum(x * y) / np.sum(x * x))
    # the median residual (contacts, a tenth of the frames or less, do not move it)
    res = float(np.median(np.linalg.norm(y - k * xr, axis=1)))
    res0 = float(np.median(np.linalg.norm(y - k0 * x, axis=1)))
    angle = float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    n = float(np.linalg.norm(axis))
    if n > 1e-9:
        axis = axis / n
    else:  # half a turn: the axis is the eigenvector of eigenvalue 1
        vals, vecs = np.linalg.eigh(0.5 * (r + r.T))
        axis = vecs[:, int(np.argmax(vals))]
    return MountFit(r, angle, axis, res, res0)


def mount_warning(fit: MountFit | None, sensor: str) -> str | None:
    """A warning when the readings follow the predicted load turned by :data:`MOUNT_MIN_DEG`
    or more, and far better than unturned (:data:`MOUNT_GAIN`)."""
    if fit is None or fit.angle_deg < MOUNT_MIN_DEG or fit.residual > MOUNT_GAIN * fit.unturned:
        return None
    ax = ", ".join(f"{v:.2f}" for v in fit.axis)
    return (
        f"the readings follow the robot's predicted load turned by {fit.angle_deg:.1f}° about "
        f"({ax}) in `{sensor}` (residual {fit.residual:.2g} against {fit.unturned:.2g} "
        "unturned, in units of the readings' noise): is the sensor mounted turned against "
        "the URDF's frame? Turn the sensor's joint in the URDF by that much"
    )
