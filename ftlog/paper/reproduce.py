"""``ftlog reproduce paper``: the paper's experiments, both methods, its tables beside ours.

Simulates experiment 1 (one session) and experiment 2 (ten sessions) twice — with the
analyze issue's sensor model and with an ideal sensor (the paper's ADAMS conditions) —,
analyzes every session with ftlog's default method and with the paper's method, scores them,
and writes Markdown and CSV tables laid out like Tables 2, 3 and 4 with the paper's values
beside ours, and PNG figures like Figures 11–15.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl

from ftlog.engine.stages import analyze
from ftlog.export.atomic import atomic_path, write_text
from ftlog.export.markdown import md_table
from ftlog.metrics.errors import accuracy_factor, contact_errors
from ftlog.options import AnalyzeOptions
from ftlog.paper.experiments import simulate_paper
from ftlog.paper.tables import TABLE2, TABLE3, TABLE4, PaperRow
from ftlog.sim.session import SensorNoise

__all__ = ["RUNS", "Estimate", "reproduce_paper"]

Progress = Callable[[str], None]

#: (column key, label, session noise, method, the paper method's pairs)
RUNS = [
    ("ftlog", "ftlog (noisy)", True, "ftlog", "spread"),
    ("paper_noisy", "paper method (noisy)", True, "paper", "spread"),
    ("paper_ideal", "paper method (ideal sensor)", False, "paper", "adjacent"),
]


@dataclass
class Estimate:
    """One method's result for one numbered row: force and point (mm), sensor frame."""

    f_d: np.ndarray
    p_d_mm: np.ndarray
    link: str | None


def _estimates(
    paths: list[Path], method: str, n_rows: int, pairs: str = "spread"
) -> list[Estimate | None]:
    """Analyze sessions; the k-th contact of the sessions, in order, is row k + 1."""
    out: list[Estimate | None] = []
    for p in paths:
        a = analyze(p, AnalyzeOptions(method=method, paper_pairs=pairs))
        assert a.scores.score is not None
        for c in a.scores.score.contacts:
            if c.event_id is None:
                out.append(None)
                continue
            ev = a.localization.events[c.event_id]
            out.append(Estimate(ev.force, a.point_at(ev, c.truth["t_peak_ns"]) * 1e3, ev.loc.link))
    if len(out) != n_rows:
        raise RuntimeError(f"expected {n_rows} contacts, found {len(out)}")
    return out


def _row_errors(row: PaperRow, est: Estimate | None) -> dict[str, float]:
    if est is None or not np.isfinite(est.p_d_mm).all():
        return {
            k: float("nan")
            for k in (
                "force_pct",
                "pos_pct",
                "pos_err_mm",
                "dpx",
                "dpy",
                "dpz",
                "dfx",
                "dfy",
                "dfz",
            )
        }
    e = contact_errors(row.f_c, est.f_d, row.p_c_mm, est.p_d_mm)
    return {
        "force_pct": e.force_pct,
        "pos_pct": e.pos_pct,
        "pos_err_mm": e.pos_err_m,
        "dpx": e.pos_abs_m[0],
        "dpy": e.pos_abs_m[1],
        "dpz": e.pos_abs_m[2],
        "dfx": e.force_abs_n[0],
        "dfy": e.force_abs_n[1],
        "dfz": e.force_abs_n[2],
    }


def _long_table(
    rows: list[PaperRow], ests: dict[str, list[Estimate | None]], experiment: int
) -> pl.DataFrame:
    """One row per (number, method): the CSV form of Tables 2 and 3."""
    recs = []
    for i, row in enumerate(rows):
        base = {
            "experiment": experiment,
            "number": row.number,
            "force_n": row.force_n,
            "fcx_n": row.f_c[0],
            "fcy_n": row.f_c[1],
            "fcz_n": row.f_c[2],
            "pcx_mm": row.p_c_mm[0],
            "pcy_mm": row.p_c_mm[1],
            "pcz_mm": row.p_c_mm[2],
            "distance_mm": float(np.linalg.norm(row.p_c_mm)),
        }
        paper = {
            "method": "paper (reported)",
            "fdx_n": row.f_d[0],
            "fdy_n": row.f_d[1],
            "fdz_n": row.f_d[2],
            "pdx_mm": row.p_d_mm[0],
            "pdy_mm": row.p_d_mm[1],
            "pdz_mm": row.p_d_mm[2],
            "dfx": row.df_n[0],
            "dfy": row.df_n[1],
            "dfz": row.df_n[2],
            "dpx": row.dp_mm[0],
            "dpy": row.dp_mm[1],
            "dpz": row.dp_mm[2],
            "force_pct": row.force_pct,
            "pos_pct": row.pos_pct,
            "pos_err_mm": float(np.linalg.norm(row.dp_mm)),
            "link": None,
        }
        recs.append({**base, **paper})
        for key, label, _, _, _ in RUNS:
            est = ests[key][i]
            err = _row_errors(row, est)
            fd = est.f_d if est is not None else np.full(3, np.nan)
            pd_ = est.p_d_mm if est is not None else np.full(3, np.nan)
            recs.append(
                {
                    **base,
                    "method": label,
                    "fdx_n": fd[0],
                    "fdy_n": fd[1],
                    "fdz_n": fd[2],
                    "pdx_mm": pd_[0],
                    "pdy_mm": pd_[1],
                    "pdz_mm": pd_[2],
                    **{
                        k: err[k]
                        for k in (
                            "dfx",
                            "dfy",
                            "dfz",
                            "dpx",
                            "dpy",
                            "dpz",
                            "force_pct",
                            "pos_pct",
                            "pos_err_mm",
                        )
                    },
                    "link": est.link if est is not None else None,
                }
            )
    return pl.DataFrame(recs).with_columns(pl.col(pl.Float64).fill_nan(None))


def _col_max(df: pl.DataFrame, method: str, col: str) -> float:
    """Largest value of ``col`` for ``method`` (NaN when none is known)."""
    vals = df.filter(pl.col("method") == method)[col].to_numpy().astype(float)
    return float(np.nanmax(vals)) if np.isfinite(vals).any() else float("nan")


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or not np.isfinite(x):
        return "—"
    return f"{x:.{digits}f}"


def _table_md(df: pl.DataFrame, title: str, what: str) -> str:
    methods = ["paper (reported)"] + [label for _, label, _, _, _ in RUNS]
    out = [f"## {title}", "", what, ""]
    # positions, per axis like the paper
    head = ["No.", "F (N)", "axis", "F_C (N)", "P_C (mm)"]
    for m in methods:
        head += [f"P_D {m}", f"ΔP {m}"]
    rows = []
    for number in df["number"].unique(maintain_order=True):
        sub = {
            m: df.filter((pl.col("number") == number) & (pl.col("method") == m)).row(0, named=True)
            for m in methods
        }
        p = sub[methods[0]]
        for ax in "xyz":
            r = [
                str(number) if ax == "x" else "",
                _fmt(p["force_n"], 0) if ax == "x" else "",
                ax,
                _fmt(p[f"fc{ax}_n"]),
                _fmt(p[f"pc{ax}_mm"], 2),
            ]
            for m in methods:
                r += [_fmt(sub[m][f"pd{ax}_mm"]), _fmt(sub[m][f"dp{ax}"])]
            rows.append(r)
    out += [md_table(head, rows), ""]
    head = ["No.", "F (N)", "‖P_C‖ (mm)"]
    head += [f"position error (%) {m}" for m in methods]
    head += [f"Euclidean (mm) {m}" for m in methods]
    head += [f"force error (%) {m}" for m in methods]
    rows = []
    for number in df["number"].unique(maintain_order=True):
        sub = {
            m: df.filter((pl.col("number") == number) & (pl.col("method") == m)).row(0, named=True)
            for m in methods
        }
        p = sub[methods[0]]
        r = [str(number), _fmt(p["force_n"], 0), _fmt(p["distance_mm"], 2)]
        r += [_fmt(sub[m]["pos_pct"], 3) for m in methods]
        r += [_fmt(sub[m]["pos_err_mm"], 3) for m in methods]
        r += [_fmt(sub[m]["force_pct"], 3) for m in methods]
        rows.append(r)
    maxima = ["max", "", ""]
    for col in ("pos_pct", "pos_err_mm", "force_pct"):
        maxima += [_fmt(_col_max(df, m, col), 3) for m in methods]
    rows.append(maxima)
    out += [
        "Summary per collision: the paper's position error (Eq. 39, "
        "Σ|ΔP|/‖P_C‖), the Euclidean error ‖P_C − P_D‖, and the force error (Eq. 36).",
        "",
        md_table(head, rows),
        "",
    ]
    return "\n".join(out)


def _omega(df: pl.DataFrame) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for m in ["paper (reported)"] + [label for _, label, _, _, _ in RUNS]:
        sub = df.filter(pl.col("method") == m)
        out[m] = {
            ax: accuracy_factor(sub[col].to_numpy().astype(float))
            for ax, col in (("x", "dpx"), ("y", "dpy"), ("z", "dpz"), ("D", "pos_pct"))
        }
    return out


def _figures(out: Path, t2: pl.DataFrame, t3: pl.DataFrame) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {
        "paper (reported)": ("k", "o"),
        "ftlog (noisy)": ("tab:blue", "s"),
        "paper method (noisy)": ("tab:red", "^"),
        "paper method (ideal sensor)": ("tab:orange", "v"),
    }
    written = []

    def save(fig: object, name: str) -> None:
        path = out / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=110)  # type: ignore[attr-defined]
        plt.close(fig)  # type: ignore[arg-type]
        written.append(path)

    def panel(
        df: pl.DataFrame,
        xcol: str,
        xlabel: str,
        cols: list[tuple[str, str]],
        rel: bool,
        title: str,
        name: str,
    ) -> None:
        fig, axes = plt.subplots(2, 3, figsize=(12, 6.6))
        for ax_, (col, label) in zip(axes.ravel(), cols, strict=True):
            for m, (color, marker) in styles.items():
                sub = df.filter(pl.col("method") == m).sort(xcol)
                y = sub[col].to_numpy().astype(float)
                if rel:
                    norm = sub["force_n"] if col.startswith("df") else sub["distance_mm"]
                    y = y / norm.to_numpy().astype(float) * 100.0
                y = np.where(y > 0, y, np.nan)
                ax_.plot(sub[xcol].to_numpy(), y, color=color, marker=marker, label=m, lw=1)
            ax_.set_yscale("log")
            ax_.set_xlabel(xlabel)
            ax_.set_ylabel(label + (" (%)" if rel else ""))
            ax_.grid(alpha=0.3, which="both")
        axes.ravel()[0].legend(fontsize=7)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        save(fig, name)

    abs_cols = [
        ("dfx", "ΔFx (N)"),
        ("dfy", "ΔFy (N)"),
        ("dfz", "ΔFz (N)"),
        ("dpx", "ΔPx (mm)"),
        ("dpy", "ΔPy (mm)"),
        ("dpz", "ΔPz (mm)"),
    ]
    rel_cols = [
        ("dfx", "φFx"),
        ("dfy", "φFy"),
        ("dfz", "φFz"),
        ("dpx", "φPx"),
        ("dpy", "φPy"),
        ("dpz", "φPz"),
    ]
    panel(
        t2,
        "force_n",
        "collision force (N)",
        abs_cols,
        False,
        "Figure 11: absolute errors against force (experiment 1)",
        "figure11.png",
    )
    panel(
        t2,
        "force_n",
        "collision force (N)",
        rel_cols,
        True,
        "Figure 12: relative errors against force (experiment 1)",
        "figure12.png",
    )
    panel(
        t3,
        "distance_mm",
        "distance ‖P_C‖ (mm)",
        abs_cols,
        False,
        "Figure 13: absolute errors against distance (experiment 2)",
        "figure13.png",
    )
    panel(
        t3,
        "distance_mm",
        "distance ‖P_C‖ (mm)",
        rel_cols,
        True,
        "Figure 14: relative errors against distance (experiment 2)",
        "figure14.png",
    )
    both = pl.concat([t2, t3])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax_, (col, label) in zip(
        axes,
        (("force_pct", "force error (%), Eq. 36"), ("pos_pct", "position error (%), Eq. 39")),
        strict=True,
    ):
        for m, (color, marker) in styles.items():
            sub = both.filter(pl.col("method") == m)
            x = (sub["experiment"] - 1) * 10 + sub["number"]
            y = sub[col].to_numpy().astype(float)
            ax_.plot(
                x.to_numpy(), np.where(y > 0, y, np.nan), color=color, marker=marker, label=m, lw=1
            )
        ax_.axvline(10.5, color="gray", lw=0.8)
        ax_.set_yscale("log")
        ax_.set_xlabel("collision (1–10: experiment 1, 11–20: experiment 2)")
        ax_.set_ylabel(label)
        ax_.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle("Figure 15: relative error of force and position", fontsize=10)
    fig.tight_layout()
    save(fig, "figure15.png")
    return written


def reproduce_paper(
    out: Path, progress: Progress | None = None, sessions: Path | None = None
) -> dict[str, object]:
    """Run everything and write ``out/``; returns the headline figures."""
    say = progress or (lambda _m: None)
    tmp_ctx = tempfile.TemporaryDirectory(prefix="ftlog-paper-")
    work = sessions or Path(tmp_ctx.name)
    work.mkdir(parents=True, exist_ok=True)
    ests: dict[int, dict[str, list[Estimate | None]]] = {1: {}, 2: {}}
    try:
        made: dict[bool, dict[int, list[Path]]] = {}
        for noisy in (True, False):
            tag = "noisy" if noisy else "ideal"
            say(f"simulating experiments 1 and 2 ({tag} sensor)")
            made[noisy] = {
                1: simulate_paper("paper-exp1", work / f"exp1_{tag}.mcap", noisy=noisy),
                2: simulate_paper("paper-exp2", work / f"exp2_{tag}.mcap", noisy=noisy),
            }
        for key, label, noisy, method, pairs in RUNS:
            say(f"analyzing with {label}")
            ests[1][key] = _estimates(made[noisy][1], method, len(TABLE2), pairs)
            ests[2][key] = _estimates(made[noisy][2], method, len(TABLE3), pairs)
    finally:
        if sessions is None:
            tmp_ctx.cleanup()
    t2 = _long_table(TABLE2, ests[1], 1)
    t3 = _long_table(TABLE3, ests[2], 2)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "table2.csv") as tmp:
        t2.write_csv(tmp, float_precision=6)
    with atomic_path(out / "table3.csv") as tmp:
        t3.write_csv(tmp, float_precision=6)
    om1, om2 = _omega(t2), _omega(t3)
    methods = ["paper (reported)"] + [label for _, label, _, _, _ in RUNS]
    t4 = pl.DataFrame(
        [
            {
                "quantity": f"ω_ΔP{ax}" if ax != "D" else "ω_ΔPD",
                "method": m,
                "experiment_1": om1[m][ax],
                "experiment_2": om2[m][ax],
                "paper_experiment_1": TABLE4[ax][0],
                "paper_experiment_2": TABLE4[ax][1],
            }
            for ax in ("x", "y", "z", "D")
            for m in methods
        ]
    )
    with atomic_path(out / "table4.csv") as tmp:
        t4.write_csv(tmp, float_precision=6)
    figs = _figures(out, t2, t3)

    noise = SensorNoise()
    rows4 = []
    for ax in ("x", "y", "z", "D"):
        name = "ω_ΔPD (%²)" if ax == "D" else f"ω_ΔP{ax} (mm²)"
        rows4.append(
            [
                name,
                f"{TABLE4[ax][0]:.4f}",
                f"{TABLE4[ax][1]:.4f}",
                *[f"{om1[m][ax]:.4g} / {om2[m][ax]:.4g}" for m in methods],
            ]
        )
    head4 = ["", "paper, Table 4: exp. 1", "exp. 2", *[f"{m}: exp. 1 / exp. 2" for m in methods]]
    maxima = {m: max(_col_max(t2, m, "pos_pct"), _col_max(t3, m, "pos_pct")) for m in methods}
    # rows ftlog leaves unlocalized: their true point lies outside paper_3dof.urdf's shapes
    # (cylinders of our choosing: the paper gives no geometry) by more than their tolerance,
    # and ftlog places no point in free air
    ours = [t.filter(pl.col("method") == "ftlog (noisy)")["pos_pct"].to_numpy() for t in (t2, t3)]
    theirs = [
        t.filter(pl.col("method") == "paper (reported)")["pos_pct"].to_numpy() for t in (t2, t3)
    ]
    unplaced = [
        f"{label} row {k + 1}"
        for label, o in zip(("Table 2", "Table 3"), ours, strict=True)
        for k in np.flatnonzero(~np.isfinite(o))
    ]
    better = all(
        bool((o[np.isfinite(o)] < p[np.isfinite(o)]).all())
        for o, p in zip(ours, theirs, strict=True)
    )
    text = [
        "# Reproduction of the paper's experiments",
        "",
        "Generated by `ftlog reproduce paper --out reports/paper`; do not edit by hand.",
        "",
        "Robot: the paper's 3-DOF arm (`fixtures/paper_3dof.urdf`; every geometric choice the "
        "paper leaves open is listed in `fixtures/README.md`). Sessions: simulated with "
        "Pinocchio (`ftlog simulate paper-exp1|paper-exp2`), wrench at 1 kHz, joints at 500 Hz; "
        "each contact lasts 300 ms and its force turns by 20° about an axis perpendicular to "
        "the table's vector, passing through it at the peak (the value compared).",
        "",
        "Columns: **paper (reported)** is the paper's own Table 2/3 value; **ftlog (noisy)** is "
        "ftlog's default method on sessions with the analyze issue's sensor model; **paper "
        "method (noisy)** is the paper's projection method with least-error search "
        "(Eqs. 5–13, adjacent frames) on the same sessions; **paper method (ideal sensor)** is "
        "the paper's method on sessions without any noise, bias or quantization (the paper's "
        "ADAMS conditions).",
        "",
        "Noise model (noisy sessions): wrench white noise σ = "
        f"{noise.force_sigma_n} N / {noise.moment_sigma_nm} N·m per axis; constant bias "
        f"{list(noise.bias)} (N, N·m); drift {list(noise.drift_per_s)} per s; encoder "
        f"quantization 2^-{noise.encoder_bits} rev; velocity noise σ = {noise.velocity_sigma} "
        f"rad/s; stamp jitter σ = {noise.stamp_jitter_s * 1e6:.0f} µs.",
        "",
        "## Headline",
        "",
        "- worst position error (Eq. 39) over both experiments: "
        + "; ".join(f"{m} {_fmt(maxima[m], 3)} %" for m in methods),
        f"- ftlog's position error is below the paper's in every row of Tables 2 and 3 it "
        f"localizes: {'yes' if better else 'no'}"
        + (
            f"; not localized: {', '.join(unplaced)} (the true point lies outside "
            "`paper_3dof.urdf`'s stand-in cylinders by more than `--shape-tolerance`: the paper "
            "gives no link geometry, and ftlog places no point in free air; "
            "`--shape-tolerance 0.03` places them)"
            if unplaced
            else ""
        ),
        "",
        _table_md(
            t2,
            "Table 2: experiment 1, different external forces",
            "Robot at rest at θ = (−π/6, −π/6, −π/4); the same point, forces 40…220 N.",
        ),
        _table_md(
            t3,
            "Table 3: experiment 2, different collision points",
            "Robot accelerating with θ̈ = (0.3491, 0.1746, 0.4363) rad/s²; 100 N at "
            "each point, peak at t = 3 s.",
        ),
        "## Table 4: accuracy factor ω (Eqs. 40–41)",
        "",
        "ω is the sample variance (1/(n−1)) over the ten collisions of an experiment of the "
        "per-axis position errors ΔP (mm) and of the position error ΔP_D (%).",
        "",
        md_table(head4, rows4),
        "",
        "## Figures",
        "",
        *[f"![{p.stem}]({p.name})" for p in figs],
        "",
        "CSV: `table2.csv`, `table3.csv` (one row per collision and method), `table4.csv`.",
        "",
    ]
    write_text(out / "README.md", "\n".join(text))
    return {
        "max_pos_pct": maxima,
        "ftlog_better_every_row": better,
        "ftlog_not_localized": unplaced,
        "omega": {"exp1": om1, "exp2": om2},
        "noise": asdict(noise),
    }
