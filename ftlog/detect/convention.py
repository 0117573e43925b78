"""The wrench's sign convention and units, from the readings against the robot's predicted load.

ftlog reads a wrench as the one the robot exerts on the sensor, in N and N·m. Drivers differ:
some report the reaction (the sensor's wrench on the robot: every sign reversed), some
report moments in N·mm (or forces in mN). Taken as they are, such readings leave the robot's
own load in the residual, and every contact comes out wrong. As the robot moves, the load
its model predicts changes along each axis; the readings follow those changes with a slope
of 1 when the convention and units are ftlog's, of −1 when reversed, of 1000 for N·mm. The
slope is fitted per axis (the readings' slow bias taken out by centring), and a convention
is taken only when every axis the motion excites agrees with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.events import robust_sigma, thin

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

    @property
    def applied(self) -> bool:
        return self.force != 1.0 or self.moment != 1.0

    def summary(self) -> str:
        """One line for report.md."""
        slopes = (
            f"slopes against the predicted load: force {self.slope_force:.3g}, moment "
            f"{self.slope_moment:.3g}"
        )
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


def _block_factor(w: F64, p: F64) -> tuple[float | None, float]:
    """The factor ``c`` of CANDIDATES with ``w ≈ c p`` on every excited axis of ``w``, ``p``
    (K, 3), centred, and the pooled slope (NaN, None when no axis is excited or they
    disagree)."""
    pp = np.sum(p * p, axis=0)
    slopes = np.sum(w * p, axis=0) / np.where(pp > 0, pp, 1.0)
    scatter = robust_sigma(w - slopes * p)
    # the fitted changes (the readings' units) against the readings' scatter about them
    change = np.abs(slopes) * np.sqrt(pp / len(p))
    excited = (pp > 0) & (change >= EXCITED * np.maximum(scatter, 1e-12))
    if not excited.any():
        return None, float("nan")
    pooled = float(np.sum((w * p)[:, excited]) / np.sum(pp[excited]))
    if pooled == 0.0:
        return None, pooled
    c = min(CANDIDATES, key=lambda k: abs(np.log(abs(pooled / k))) if pooled * k > 0 else np.inf)
    agree = all(s * c > 0 and abs(np.log(s / c)) <= np.log(SPREAD) for s in slopes[excited])
    return (c if agree else None), pooled


def fit_convention(wrench: F64, pred: F64, valid: NDArray[np.bool_]) -> WrenchScale:
    """The recorded wrench's convention against the predicted load.

    Parameters
    ----------
    wrench, pred : ndarray, shape (N, 6)
        Recorded and predicted wrench, sensor frame (pred NaN where no joint state).
    valid : ndarray, shape (N,)

    Returns
    -------
    WrenchScale
        The factors that bring the recording to ftlog's convention (their inverse of the
        fitted one: ``force`` −1 for a reversed reading, ``moment`` 1e-3 for N·mm); 1.0 each
        unless both the force's and the moment's axes agree on a convention with one sign
        (a reaction reverses both; a sensor frame turned half a turn reverses some axes
        only, which :mod:`ftlog.dynamics.sensor_link`'s warning names instead).
    """
    ok = np.flatnonzero(valid & np.isfinite(pred).all(axis=1) & np.isfinite(wrench).all(axis=1))
    rows = thin(ok, MAX_ROWS)
    if len(rows) < 100:
        return WrenchScale()
    w = wrench[rows] - wrench[rows].mean(axis=0)
    p = pred[rows] - pred[rows].mean(axis=0)
    cf, sf = _block_factor(w[:, :3], p[:, :3])
    cm, sm = _block_factor(w[:, 3:], p[:, 3:])
    if cf is None or cm is None or cf * cm < 0 or (cf == 1.0 and cm == 1.0):
        return WrenchScale(slope_force=sf, slope_moment=sm)
    return WrenchScale(1.0 / cf, 1.0 / cm, sf, sm, "estimated")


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
    how = (
        f" (slopes against the predicted load: force {scale.slope_force:.3g}, moment "
        f"{scale.slope_moment:.3g})"
    )
    return (
        "; ".join(parts)
        + how
        + f"; --wrench-scale={scale.force:g},{scale.moment:g} says so, 1,1 takes it as recorded"
    )
