"""Errors of a located contact against ground truth: the paper's Eqs. 34–39, the Euclidean
error, and the accuracy factor ω of Eqs. 40–41.

The paper's percentages are not Euclidean: its "position error (%)" (Eq. 39) is
``(|ΔPx| + |ΔPy| + |ΔPz|) / ‖P_C‖`` and its "force error (%)" (Eq. 36) is
``|‖F_D‖ − ‖F_C‖| / ‖F_C‖``. Both are given here as the paper computes them, beside the
Euclidean position error in metres and in percent of ‖P_C‖.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ContactErrors", "accuracy_factor", "contact_errors"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ContactErrors:
    """Errors of one estimate (``*_d``) against the truth (``*_c``), SI units.

    Attributes
    ----------
    force_abs_n : ndarray, shape (3,)
        Eq. 34, ``|F_C − F_D|`` per axis.
    force_rel : ndarray, shape (3,)
        Eq. 35, ``|F_C − F_D| / ‖F_C‖``.
    force_pct : float
        Eq. 36 in %, ``|‖F_D‖ − ‖F_C‖| / ‖F_C‖ · 100``.
    pos_abs_m : ndarray, shape (3,)
        Eq. 37, ``|P_C − P_D|`` per axis.
    pos_rel : ndarray, shape (3,)
        Eq. 38, ``|P_C − P_D| / ‖P_C‖``.
    pos_pct : float
        Eq. 39 in %, ``Σ|ΔP| / ‖P_C‖ · 100``.
    pos_err_m : float
        Euclidean ``‖P_C − P_D‖``.
    pos_err_pct : float
        ``‖P_C − P_D‖ / ‖P_C‖ · 100``.
    """

    force_abs_n: F64
    force_rel: F64
    force_pct: float
    pos_abs_m: F64
    pos_rel: F64
    pos_pct: float
    pos_err_m: float
    pos_err_pct: float


def contact_errors(
    f_true: ArrayLike, f_est: ArrayLike, p_true: ArrayLike, p_est: ArrayLike
) -> ContactErrors:
    """Eqs. 34–39 and the Euclidean error for one contact (vectors of shape (3,))."""
    fc, fd = np.asarray(f_true, float), np.asarray(f_est, float)
    pc, pd = np.asarray(p_true, float), np.asarray(p_est, float)
    nfc, npc = float(np.linalg.norm(fc)), float(np.linalg.norm(pc))
    df, dp = np.abs(fc - fd), np.abs(pc - pd)
    return ContactErrors(
        df,
        df / nfc,
        abs(float(np.linalg.norm(fd)) - nfc) / nfc * 100.0,
        dp,
        dp / npc,
        float(dp.sum()) / npc * 100.0,
        float(np.linalg.norm(pc - pd)),
        float(np.linalg.norm(pc - pd)) / npc * 100.0,
    )


def accuracy_factor(values: ArrayLike) -> float:
    """ω of Eqs. 40–41: the sample variance ``1/(n−1) Σ (x_i − x̄)²`` of ``values`` (n,);
    NaN for fewer than two values."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return float("nan")
    return float(np.sum((x - x.mean()) ** 2) / (x.size - 1))
