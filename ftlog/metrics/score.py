"""Score detected events against the ground truth a simulated session carries."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftlog.errors import AnalysisError
from ftlog.metrics.errors import ContactErrors, contact_errors

__all__ = ["GROUND_TRUTH_METADATA", "Score", "ScoredContact", "load_truth", "score"]

GROUND_TRUTH_METADATA = "ftlog.ground_truth"


@dataclass
class ScoredContact:
    """One ground-truth contact and the event matched to it (if any)."""

    truth: dict[str, Any]
    event_id: int | None
    link_ok: bool
    errors: ContactErrors | None


@dataclass
class Score:
    """Matches, misses and false events of a session."""

    contacts: list[ScoredContact]
    false_events: list[int]

    @property
    def n_found(self) -> int:
        return sum(c.event_id is not None for c in self.contacts)

    def medians(self) -> dict[str, float]:
        """Median Euclidean position error (m), force error (%), paper position error (%)."""
        errs = [c.errors for c in self.contacts if c.errors is not None]
        if not errs:
            return {"pos_err_m": float("nan"), "force_pct": float("nan"), "pos_pct": float("nan")}
        return {
            "pos_err_m": float(np.median([e.pos_err_m for e in errs])),
            "force_pct": float(np.median([e.force_pct for e in errs])),
            "pos_pct": float(np.median([e.pos_pct for e in errs])),
        }


def load_truth(metadata: dict[str, dict[str, str]]) -> dict[str, Any] | None:
    """The ground truth stored in a recording's metadata, or None."""
    rec = metadata.get(GROUND_TRUTH_METADATA)
    if rec is None:
        return None
    try:
        truth = json.loads(rec["json"])
        _ = [
            (c["t_start_ns"], c["t_end_ns"], c["p_sensor_m"], c["f_peak_n"])
            for c in truth["contacts"]
        ]
    except (KeyError, TypeError, ValueError) as exc:
        raise AnalysisError(f"the recording's ground truth is malformed ({exc})") from None
    return truth  # type: ignore[no-any-return]


def score(
    truth: dict[str, Any],
    events: list[dict[str, Any]],
) -> Score:
    """Match events to true contacts by time overlap of their half-open windows.

    ``events`` rows need ``event_id, t_start_ns, t_end_ns, link, force (3,), p_at(t_ns)``:
    ``p_at`` gives the estimated point in the sensor frame at a time (the robot moves, so
    the estimate is compared with the truth at the true peak instant).
    """
    used: set[int] = set()
    out = []
    for c in truth["contacts"]:
        match = None
        for ev in events:
            if ev["event_id"] in used:
                continue
            if ev["t_start_ns"] < c["t_end_ns"] and c["t_start_ns"] < ev["t_end_ns"]:
                match = ev
                break
        if match is None:
            out.append(ScoredContact(c, None, False, None))
            continue
        used.add(match["event_id"])
        p_est = match["p_at"](c["t_peak_ns"])
        errs = None
        if np.all(np.isfinite(p_est)):
            errs = contact_errors(c["f_peak_n"], match["force"], c["p_sensor_m"], p_est)
        out.append(ScoredContact(c, match["event_id"], match["link"] == c["link"], errs))
    false = [ev["event_id"] for ev in events if ev["event_id"] not in used]
    return Score(out, false)
