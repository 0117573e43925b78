"""``ftlog check fixtures/``: re-analyze stored sessions and compare with their expected results.

Each ``fixtures/expected/*.json`` (layout in ``schemas/expected.json``) names one or more
sessions of the fixtures folder, the analysis options, per session the events (peak time,
link, peak force, point) and the ground-truth score, the accuracy factor ω over all the
group's contacts, and the tolerance of every field. A result that moves past its tolerance is
printed as one line ``file: field: expected X, got Y (tolerance T)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftlog import __version__
from ftlog.engine.result import Analysis
from ftlog.engine.stages import analyze
from ftlog.errors import FtlogError
from ftlog.export.atomic import write_text
from ftlog.metrics.errors import accuracy_factor
from ftlog.options import AnalyzeOptions

__all__ = ["TOLERANCES", "CheckError", "CheckReport", "check", "results_omega"]

TOLERANCES = {
    "n_events": 0,
    "t_peak_ns": 3_000_000,
    "peak_force_n": 0.05,
    "p_sensor_m": 5e-4,
    "link": 0,
    "n_found": 0,
    "n_false": 0,
    "median_pos_err_m": 5e-4,
    "median_force_pct": 0.05,
    "omega": 0.05,  # relative
    "residual_force_rms_n": 0.01,
    "residual_moment_rms_nm": 0.002,
}


class CheckError(FtlogError):
    """An expected-results file is missing or malformed."""


@dataclass
class CheckReport:
    """What ``check`` found: one line per difference, and what was checked."""

    diffs: list[str] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)


def _num(x: float, digits: int) -> float | None:
    return None if not np.isfinite(x) else round(float(x), digits)


def _summary(a: Analysis) -> dict[str, Any]:
    events = [
        {
            "t_peak_ns": e.t_peak_ns,
            "link": e.loc.link,
            "peak_force_n": round(e.peak_force_n, 6),
            "p_sensor_m": [_num(x, 7) for x in e.loc.p_sensor],
        }
        for e in a.localization.events
    ]
    out: dict[str, Any] = {
        "n_events": len(events),
        "events": events,
        "residual": {
            "residual_force_rms_n": _num(a.compensation.residual.force_rms_n, 6),
            "residual_moment_rms_nm": _num(a.compensation.residual.moment_rms_nm, 6),
        },
    }
    if a.scores.score is not None:
        med = a.scores.score.medians()
        out["score"] = {
            "n_found": a.scores.score.n_found,
            "n_false": len(a.scores.score.false_events),
            "median_pos_err_m": _num(med["pos_err_m"], 7),
            "median_force_pct": _num(med["force_pct"], 6),
            "pos_pct": [
                None if c.errors is None else _num(c.errors.pos_pct, 6)
                for c in a.scores.score.contacts
            ],
        }
    return out


def results_omega(results: dict[str, dict[str, Any]]) -> float | None:
    """The accuracy factor (:func:`~ftlog.metrics.errors.accuracy_factor`, rounded to 6
    places) of the position errors (``score.pos_pct``) of every scored contact in
    ``results`` (an expected-results file's: session name to its result); None for fewer
    than two."""
    vals = [
        v for r in results.values() for v in r.get("score", {}).get("pos_pct", []) if v is not None
    ]
    w = accuracy_factor(vals)
    return None if not np.isfinite(w) else round(w, 6)


def _run(folder: Path, spec: dict[str, Any]) -> tuple[dict[str, dict[str, Any]], float | None]:
    o = spec.get("options", {})
    opts = AnalyzeOptions(
        method=o.get("method", "ftlog"),
        identify=o.get("identify"),
        paper_pairs=o.get("paper_pairs", "spread"),
        package_paths=[folder / p for p in o.get("package_paths", [])],
    )
    results = {s: _summary(analyze(folder / s, opts)) for s in spec["sessions"]}
    return results, results_omega(results)


def _close(exp: Any, got: Any, tol: float) -> bool:
    if exp is None or got is None:
        return exp is got
    return abs(float(exp) - float(got)) <= tol


def _compare(
    name: str, exp: dict[str, Any], got: dict[str, Any], tol: dict[str, float], out: list[str]
) -> None:
    def diff(fieldname: str, e: Any, g: Any, t: float) -> None:
        out.append(f"{name}: {fieldname}: expected {e}, got {g} (tolerance {t})")

    if exp["n_events"] != got["n_events"]:
        diff("n_events", exp["n_events"], got["n_events"], 0)
    for k, (e, g) in enumerate(zip(exp["events"], got["events"], strict=False)):
        for key in ("t_peak_ns", "peak_force_n"):
            if not _close(e[key], g[key], tol[key]):
                diff(f"events[{k}].{key}", e[key], g[key], tol[key])
        if e["link"] != g["link"]:
            diff(f"events[{k}].link", e["link"], g["link"], 0)
        for i, ax in enumerate("xyz"):
            if not _close(e["p_sensor_m"][i], g["p_sensor_m"][i], tol["p_sensor_m"]):
                diff(
                    f"events[{k}].p{ax}_m",
                    e["p_sensor_m"][i],
                    g["p_sensor_m"][i],
                    tol["p_sensor_m"],
                )
    for key, e_r in exp.get("residual", {}).items():  # older files have none
        g_r = got["residual"].get(key)
        if not _close(e_r, g_r, tol[key]):
            diff(f"residual.{key}", e_r, g_r, tol[key])
    es, gs = exp.get("score"), got.get("score")
    if (es is None) != (gs is None):
        diff("score", es is not None, gs is not None, 0)
    elif es is not None and gs is not None:
        for key in ("n_found", "n_false", "median_pos_err_m", "median_force_pct"):
            if not _close(es[key], gs[key], tol[key]):
                diff(f"score.{key}", es[key], gs[key], tol[key])


def check(folder: Path, update: bool = False, progress: Any = None) -> CheckReport:
    """Check (or with ``update``, rewrite) every expected-results file under
    ``folder/expected``."""
    say = progress or (lambda _m: None)
    files = sorted((folder / "expected").glob("*.json"))
    if not files:
        raise CheckError(f"{folder}: no expected results (expected/*.json)")
    report = CheckReport()
    for path in files:
        try:
            spec = json.loads(path.read_text())
            sessions = spec["sessions"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CheckError(f"{path}: not an expected-results file ({exc})") from None
        say(f"checking {path.name} ({len(sessions)} session(s))")
        results, omega = _run(folder, spec)
        if update:
            spec.update(
                {
                    "ftlog_version": __version__,
                    "results": results,
                    "omega": omega,
                    "tolerances": {**TOLERANCES, **spec.get("tolerances", {})},
                }
            )
            write_text(path, json.dumps(spec, indent=1) + "\n")
            report.checked.append(path.name)
            continue
        tol = {**TOLERANCES, **spec.get("tolerances", {})}
        for s in sessions:
            if s not in spec.get("results", {}):
                report.diffs.append(f"{path.name}: {s}: no expected result (run with --update)")
                continue
            _compare(f"{path.name}: {s}", spec["results"][s], results[s], tol, report.diffs)
        e_w, g_w = spec.get("omega"), omega
        if (e_w is None) != (g_w is None) or (
            e_w is not None
            and g_w is not None
            and abs(e_w - g_w) > tol["omega"] * max(abs(e_w), 1e-12)
        ):
            report.diffs.append(
                f"{path.name}: omega: expected {e_w}, got {g_w} "
                f"(tolerance {tol['omega']:g} relative)"
            )
        report.checked.append(path.name)
    return report
