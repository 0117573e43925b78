"""The paper's localization method (``ftlog analyze --method paper``), Eqs. 5–13.

For two frames (1, 2) of a contact, each line of action ``P × F = M`` is projected on the
three coordinate planes of the sensor frame (Eq. 5); the plane whose two projected lines
differ most in slope is chosen (η, Eqs. 7–8); the projected lines are intersected there and
the missing coordinate is taken back on each 3-D line (Eqs. 9–10), giving P1 and P2, whose
midpoint is the estimate (Eq. 11). Over every pair of adjacent frames of the contact, the
estimate with the smallest precision factor |ζ| = |P × F − M| (Eqs. 12–13, evaluated on
the pair's own two frames, averaged) is the result.

Where the paper's text is wrong or silent, this module chooses, and says so:

- Eq. 2 as printed pairs its first row with Mx; the algebra of Eq. 1 (M = P × F) pairs it
  with Mz. Eqs. 5, 9 and 13 are used in the form that follows from Eq. 1.
- Eq. 9's third row (the missing z from ``My = z Fx − x Fz``) is printed with −Fx for z;
  from Eq. 1 it is +Fx.
- For the XOZ and YOZ planes the paper gives no third row; the missing coordinate is taken
  from whichever of its two rows of Eq. 1 has the larger coefficient on it.
- θ (Eq. 8) is compared in absolute value; a plane whose slope is undefined (a zero
  denominator) is never chosen.

Everything is vectorized over the pairs of a contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.rows import finite_rows

__all__ = [
    "PAIRS",
    "PLANES",
    "PaperResult",
    "localize_paper",
    "pair_points",
    "spread_stride",
    "zeta",
]

F64 = NDArray[np.float64]
PLANES = ("XOY", "XOZ", "YOZ")


@dataclass(frozen=True)
class PaperResult:
    """The paper method's estimate for one contact.

    Attributes
    ----------
    p_sensor : ndarray, shape (3,)
        The chosen point, sensor frame, m (NaN when no pair could be solved).
    zeta : float
        Its |ζ|, N·m.
    pair : int
        Index of the first frame of the chosen pair.
    plane : str
        The projection plane η chose for it.
    """

    p_sensor: F64
    zeta: float
    pair: int
    plane: str


def _solve2(a11: F64, a12: F64, a21: F64, a22: F64, b1: F64, b2: F64) -> tuple[F64, F64]:
    det = a11 * a22 - a12 * a21
    with np.errstate(divide="ignore", invalid="ignore"):
        return (b1 * a22 - a12 * b2) / det, (a11 * b2 - b1 * a21) / det


def pair_points(f1: F64, m1: F64, f2: F64, m2: F64) -> tuple[F64, NDArray[np.int64]]:
    """Eqs. 5–11 for many pairs at once.

    Parameters
    ----------
    f1, m1, f2, m2 : ndarray, shape (K, 3)
        Force (N) and moment (N·m) of the first and second frame of each pair, sensor frame.

    Returns
    -------
    p : ndarray, shape (K, 3)
        Midpoints P = (P1 + P2) / 2 (NaN where the chosen system is singular).
    plane : ndarray, shape (K,), int
        0 XOY, 1 XOZ, 2 YOZ.
    """
    fx1, fy1, fz1 = f1.T
    fx2, fy2, fz2 = f2.T
    mx1, my1, mz1 = m1.T
    mx2, my2, mz2 = m2.T
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.abs(
            np.stack([fy1 / fx1 - fy2 / fx2, fz1 / fx1 - fz2 / fx2, fy1 / fz1 - fy2 / fz2], axis=1)
        )
    theta = np.where(np.isfinite(theta), theta, -1.0)
    plane = np.argmax(theta, axis=1)

    out = np.full((len(f1), 3), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        # XOY (Eq. 9, 10): Fy Fz x − Fx Fz y = −Fx Mx − Fy My; z from My = z Fx − x Fz
        x, y = _solve2(
            fy1 * fz1,
            -fx1 * fz1,
            fy2 * fz2,
            -fx2 * fz2,
            -fx1 * mx1 - fy1 * my1,
            -fx2 * mx2 - fy2 * my2,
        )
        z1 = (my1 + fz1 * x) / fx1
        z2 = (my2 + fz2 * x) / fx2
        xoy = np.stack([x, y, 0.5 * (z1 + z2)], axis=1)
        # XOZ: Fy Fz x − Fx Fy z = Fx Mx + Fz Mz; y from Mz = x Fy − y Fx or Mx = y Fz − z Fy
        x, z = _solve2(
            fy1 * fz1,
            -fx1 * fy1,
            fy2 * fz2,
            -fx2 * fy2,
            fx1 * mx1 + fz1 * mz1,
            fx2 * mx2 + fz2 * mz2,
        )

        def y_of(fx: F64, fy: F64, fz: F64, mx: F64, mz: F64) -> F64:
            return np.where(np.abs(fx) >= np.abs(fz), (x * fy - mz) / fx, (mx + z * fy) / fz)

        xoz = np.stack(
            [x, 0.5 * (y_of(fx1, fy1, fz1, mx1, mz1) + y_of(fx2, fy2, fz2, mx2, mz2)), z], axis=1
        )
        # YOZ: Fx Fz y − Fx Fy z = −Fy My − Fz Mz; x from My = z Fx − x Fz or Mz = x Fy − y Fx
        y, z = _solve2(
            fx1 * fz1,
            -fx1 * fy1,
            fx2 * fz2,
            -fx2 * fy2,
            -fy1 * my1 - fz1 * mz1,
            -fy2 * my2 - fz2 * mz2,
        )

        def x_of(fx: F64, fy: F64, fz: F64, my: F64, mz: F64) -> F64:
            return np.where(np.abs(fz) >= np.abs(fy), (z * fx - my) / fz, (mz + y * fx) / fy)

        yoz = np.stack(
            [0.5 * (x_of(fx1, fy1, fz1, my1, mz1) + x_of(fx2, fy2, fz2, my2, mz2)), y, z], axis=1
        )
    for k, cand in enumerate((xoy, xoz, yoz)):
        sel = plane == k
        out[sel] = cand[sel]
    out[~finite_rows(out)] = np.nan
    return out, plane


def zeta(p: F64, f: F64, m: F64) -> F64:
    """Eq. 13: ζ = P × F − M, shape (K, 3), for points and frames paired row by row."""
    out: F64 = np.cross(p, f) - m
    return out


PAIRS = ("spread", "adjacent")


def spread_stride(force: F64, fraction: float = 0.5) -> int:
    """The frame spacing at which a contact's lines are well conditioned: the least stride
    whose median angle between the paired forces reaches ``fraction`` of the angle the force
    turns over the whole contact (first against last tenth of its frames). Adjacent frames
    of a 1 kHz recording are nearly parallel; their intersection is noise."""
    k = len(force)
    if k < 4:
        return 1
    u = force / np.linalg.norm(force, axis=1, keepdims=True)
    tenth = max(1, k // 10)
    a, b = u[:tenth].mean(axis=0), u[-tenth:].mean(axis=0)
    total = float(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1)))
    for s in np.unique(np.geomspace(1, k - 1, 24).round().astype(int)):
        cos = np.clip(np.einsum("ij,ij->i", u[:-s], u[s:]), -1, 1)
        if float(np.median(np.arccos(cos))) >= fraction * total:
            return int(s)
    return k - 1


def localize_paper(force: F64, moment: F64, stride: int = 1) -> PaperResult:
    """The least-error search (Eqs. 12–13) over pairs of frames ``stride`` apart (the paper:
    adjacent frames; :func:`spread_stride` for pairs across the contact).

    Parameters
    ----------
    force, moment : ndarray, shape (K, 3)
        External wrench of the contact's frames, sensor frame, in time order.
    """
    if len(force) <= stride:
        return PaperResult(np.full(3, np.nan), float("nan"), -1, "")
    f1, m1 = force[:-stride], moment[:-stride]
    f2, m2 = force[stride:], moment[stride:]
    p, plane = pair_points(f1, m1, f2, m2)
    z = 0.5 * (np.linalg.norm(zeta(p, f1, m1), axis=1) + np.linalg.norm(zeta(p, f2, m2), axis=1))
    z = np.where(np.isfinite(z), z, np.inf)
    if not np.isfinite(z).any():
        return PaperResult(np.full(3, np.nan), float("nan"), -1, "")
    k = int(np.argmin(z))
    return PaperResult(p[k], float(z[k]), k, PLANES[int(plane[k])])
