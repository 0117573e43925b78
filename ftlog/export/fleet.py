"""``fleet.csv``, ``fleet.md`` and ``fleet_errors.png``: the fleet report of ``ftlog batch``.

Standard library only unless the sessions carry ground truth (numpy for ω, matplotlib for
the plot): the batch process writes it after the last session, so its imports would be
time the batch waits."""

from __future__ import annotations

import csv
import io
import math
import statistics
from pathlib import Path
from typing import Any

from ftlog.export.atomic import atomic_path, write_text
from ftlog.export.markdown import md_table

__all__ = ["FLEET_COLUMNS", "FLOAT_COLUMNS", "write_fleet_report"]

FLEET_COLUMNS = (
    "session",
    "status",
    "robot",
    "sensor",
    "duration_s",
    "events",
    "localized",
    "residual_rms_n",
    "residual_rms_nm",
    "found",
    "false_events",
    "median_pos_err_m",
    "median_force_pct",
    "warnings",
    "error",
)
FLOAT_COLUMNS = frozenset(
    ("duration_s", "residual_rms_n", "residual_rms_nm", "median_pos_err_m", "median_force_pct")
)


def _csv_cell(key: str, x: object) -> str:
    """SI values with six decimals, as every ftlog table; empty for a missing value."""
    if x is None:
        return ""
    if key in FLOAT_COLUMNS:
        v = float(x)  # type: ignore[arg-type]
        return f"{v:.6f}" if math.isfinite(v) else ("NaN" if math.isnan(v) else f"{v}")
    return str(x)


def _omega_rows(contacts: list[dict[str, Any]], group: str) -> list[list[object]]:
    import numpy as np

    from ftlog.metrics.errors import accuracy_factor

    rows: list[list[object]] = []
    keys = sorted({c[group] for c in contacts})
    for k in keys:
        cs = [c for c in contacts if c[group] == k and c["pos_pct"] is not None]
        if not cs:
            continue
        dp = np.array([c["dp_m"] for c in cs]) * 1e3
        rows.append(
            [
                k,
                len(cs),
                accuracy_factor(dp[:, 0]),
                accuracy_factor(dp[:, 1]),
                accuracy_factor(dp[:, 2]),
                accuracy_factor([c["pos_pct"] for c in cs]),
                statistics.median(c["pos_err_m"] for c in cs) * 1e3,
            ]
        )
    return rows


def write_fleet_report(summaries: list[dict[str, Any]], out: Path) -> None:
    """``fleet.csv``, ``fleet.md`` and (with matplotlib) ``fleet_errors.png`` in ``out``."""
    rows = [
        {k: (len(s.get(k, [])) if k == "warnings" else s.get(k)) for k in FLEET_COLUMNS}
        for s in summaries
    ]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(FLEET_COLUMNS)
    w.writerows([_csv_cell(k, r[k]) for k in FLEET_COLUMNS] for r in rows)
    write_text(out / "fleet.csv", buf.getvalue())
    contacts = [
        {**c, "robot": s.get("robot"), "session": s["session"]}
        for s in summaries
        if s.get("status") == "ok"
        for c in s.get("contacts", [])
    ]
    ok = [s for s in summaries if s.get("status") == "ok"]
    text = [
        "# ftlog fleet report",
        "",
        f"{len(summaries)} sessions ({len(ok)} analyzed, {len(summaries) - len(ok)} failed), "
        f"{sum(s.get('events', 0) for s in ok)} events, "
        f"{sum(s.get('duration_s', 0.0) for s in ok):.1f} s of recording.",
        "",
    ]
    head = (
        "session",
        "status",
        "robot",
        "duration_s",
        "events",
        "residual_rms_n",
        "found",
        "false_events",
        "median_pos_err_m",
        "median_force_pct",
    )
    text += [md_table(head, [[r[k] for k in head] for r in rows]), ""]
    if contacts:
        all_row = _omega_rows([{**c, "all": "all"} for c in contacts], "all")
        text += [
            "## Accuracy factor ω (Eqs. 40–41) over the fleet's contacts",
            "",
            "ω is the sample variance (1/(n−1)) of the per-axis position errors ΔP (mm²) "
            "and of the position error ΔP_D (Eq. 39, %²); the median Euclidean error "
            "beside it.",
            "",
        ]
        ohead = ("group", "contacts", "ω_ΔPx", "ω_ΔPy", "ω_ΔPz", "ω_ΔPD", "median error (mm)")
        text += [
            md_table(ohead, all_row),
            "",
            "Per robot:",
            "",
            md_table(ohead, _omega_rows(contacts, "robot")),
            "",
            "Per link:",
            "",
            md_table(ohead, _omega_rows(contacts, "link")),
            "",
        ]
        if _plot(contacts, out / "fleet_errors.png"):
            text += ["![errors](fleet_errors.png)", ""]
    failed = [s for s in summaries if s.get("status") != "ok"]
    if failed:
        text += (
            ["## Failed sessions", ""]
            + [f"- `{s['session']}`: {s['error']}" for s in failed]
            + [""]
        )
    write_text(out / "fleet.md", "\n".join(text))


def _plot(contacts: list[dict[str, Any]], path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    cs = [c for c in contacts if c["pos_err_m"] is not None]
    if not cs:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for robot in sorted({c["robot"] for c in cs}):
        sub = [c for c in cs if c["robot"] == robot]
        err = [c["pos_err_m"] * 1e3 for c in sub]
        axes[0].scatter([c["distance_m"] * 1e3 for c in sub], err, s=12, label=robot)
        axes[1].scatter([c["force_n"] for c in sub], err, s=12, label=robot)
    for ax, xl in zip(axes, ("distance from the sensor (mm)", "peak force (N)"), strict=True):
        ax.set_xlabel(xl)
        ax.set_ylabel("position error (mm)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle("Localization error across the fleet", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return True
