"""How far the localization's own confidence can be trusted, against ground truth: a
reliability table of the chosen link's share and the coverage of ``r95``.

Among the localized contacts, grouped by the chosen link's share of the evidence: how many
are on the right link (a share of 0.9 or more should be right at least 95 % of the time),
and how many true points lie within ``r95`` of the estimate (95 % is what r95 claims; 90 %
is the target over a session's few contacts) and within 3× it (every one).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["SHARE_BINS", "CalibrationRow", "LocalizedContact", "calibration"]

#: the share groups, from the most confident down: (label, lowest share)
SHARE_BINS = (("share ≥ 0.9", 0.9), ("0.5 ≤ share < 0.9", 0.5), ("share < 0.5", 0.0))


@dataclass(frozen=True)
class LocalizedContact:
    """One true contact whose event was localized: the chosen link's share and r95 (m),
    whether the link is the true one, and the point's Euclidean error (m)."""

    share: float
    r95_m: float
    link_ok: bool
    pos_err_m: float


@dataclass(frozen=True)
class CalibrationRow:
    """One share group (or all of them): ``n`` contacts, ``right`` on the true link,
    ``within`` true points within r95 and ``within3`` within 3× r95, ``worst`` the largest
    error over r95 (NaN with none)."""

    label: str
    n: int
    right: int
    within: int
    within3: int
    worst: float


def calibration(contacts: Sequence[LocalizedContact]) -> list[CalibrationRow]:
    """The rows of :data:`SHARE_BINS` that hold contacts, then ``all``."""

    def row(label: str, group: list[LocalizedContact]) -> CalibrationRow:
        ratio = [
            c.pos_err_m / c.r95_m if c.r95_m > 0 else float("inf")
            for c in group
            if np.isfinite(c.pos_err_m) and np.isfinite(c.r95_m)
        ]
        return CalibrationRow(
            label,
            len(group),
            sum(c.link_ok for c in group),
            sum(r <= 1.0 for r in ratio),
            sum(r <= 3.0 for r in ratio),
            max(ratio) if ratio else float("nan"),
        )

    out, upper = [], float("inf")
    for label, lo in SHARE_BINS:
        group = [c for c in contacts if lo <= c.share < upper]
        upper = lo
        if group:
            out.append(row(label, group))
    return [*out, row("all", list(contacts))]
