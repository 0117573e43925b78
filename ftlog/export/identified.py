"""Outputs of an identification: the URDF, ``<stem>.params.csv`` and ``<stem>.md``.

The CSV layout is documented in ``schemas/identified_params.json``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from ftlog import __version__
from ftlog.dynamics.parameter_fit import CHANNELS, body_names
from ftlog.dynamics.regressor import N_PARAMS, params_to_inertial
from ftlog.export.atomic import write_text
from ftlog.export.markdown import md_table
from ftlog.export.tables import write_csv
from ftlog.export.urdf import identified_urdf
from ftlog.identification import Identification

__all__ = ["params_frame", "render", "write_identification"]


def params_frame(ident: Identification) -> pl.DataFrame:
    """One row per base parameter, then per session a row per bias and drift channel."""
    f, s = ident.fit, ident.structure
    cons = ident.beta_consistent
    rows: list[dict[str, Any]] = []
    for k, name in enumerate(s.names):
        rows.append(
            {
                "kind": "base",
                "name": name,
                "session": None,
                "nominal": float(f.beta_prior[k]),
                "identified": float(f.beta[k]),
                "consistent": float(cons[k]),
                "sigma": float(f.beta_sigma[k]),
                "prior_sigma": float(f.beta_prior_sigma[k]),
                "excited": bool(f.excited[k]),
            }
        )
    for sf in ident.sessions:
        for kind, vals in (("bias", sf.bias_mid), ("drift_per_s", sf.drift)):
            for ch, v in zip(CHANNELS, vals, strict=True):
                rows.append(
                    {
                        "kind": kind,
                        "name": ch,
                        "session": sf.name,
                        "nominal": None,
                        "identified": float(v),
                        "consistent": float(v),
                        "sigma": None,
                        "prior_sigma": None,
                        "excited": True,
                    }
                )
    schema = {
        "kind": pl.String,
        "name": pl.String,
        "session": pl.String,
        "nominal": pl.Float64,
        "identified": pl.Float64,
        "consistent": pl.Float64,
        "sigma": pl.Float64,
        "prior_sigma": pl.Float64,
        "excited": pl.Boolean,
    }
    return pl.DataFrame(rows, schema=schema, orient="row")


def render(ident: Identification, urdf_name: str | None, notes: list[str]) -> str:
    """The identification's Markdown report."""
    f = ident.fit
    n_exc = int(f.excited.sum())
    out = [
        "# ftlog identification",
        "",
        f"ftlog {__version__}; {len(f.beta)} base parameters ({n_exc} excited by the data), "
        f"{f.n_frames} collision-free frames of {len(ident.sessions)} session(s), "
        f"{ident.rounds} detection → identification rounds.",
        "",
    ]
    if urdf_name:
        out += [f"Identified URDF: `{urdf_name}` (only `<inertial>` elements changed).", ""]
    out += [
        "## Residual (collision-free frames)",
        "",
        "RMS of |F| and |M| after a bias with linear drift, nominal against identified model.",
        "",
        md_table(
            (
                "session",
                "frames used",
                "contacts excluded",
                "nominal |F| (N)",
                "nominal |M| (N·m)",
                "identified |F| (N)",
                "identified |M| (N·m)",
            ),
            [
                (s.name, s.n_used, s.n_events, *s.rms_nominal, *s.rms_identified)
                for s in ident.sessions
            ],
        ),
        "",
        "Noise per channel (N, N·m): "
        + ", ".join(f"{c} {v:.3g}" for c, v in zip(CHANNELS, f.sigma, strict=True))
        + ".",
        f"Condition number of the column-scaled information matrix: {f.condition:.3g}.",
        "",
        "## Base parameters",
        "",
        "Units: kg, kg·m, kg·m². `(+k)`: k other parameters regroup into it. σ is robust to",
        "correlated residuals (sandwich over 0.2 s blocks); excited: σ below half the prior's.",
        "",
        md_table(
            ("parameter", "nominal", "identified", "consistent", "σ", "prior σ", "excited"),
            [
                (
                    n,
                    f.beta_prior[k],
                    f.beta[k],
                    ident.beta_consistent[k],
                    f.beta_sigma[k],
                    f.beta_prior_sigma[k],
                    "yes" if f.excited[k] else "no",
                )
                for k, n in enumerate(ident.structure.names)
            ],
        ),
        "",
        "## Bodies",
        "",
        "Physically consistent parameters written to the URDF (centre of mass in the body frame).",
        "",
    ]
    rows = []
    names = body_names(ident.nominal)
    for b in ident.fitted_bodies:
        sl = slice(N_PARAMS * b, N_PARAMS * (b + 1))
        m0, c0, _ = params_to_inertial(ident.pi_nominal[sl])
        m1, c1, i1 = params_to_inertial(ident.pi[sl])
        rows.append(
            (
                names[b],
                m0,
                m1,
                _mm(c0),
                _mm(c1),
                ", ".join(f"{x:.4g}" for x in np.linalg.eigvalsh(i1)),
            )
        )
    out += [
        md_table(
            (
                "body",
                "nominal mass (kg)",
                "mass (kg)",
                "nominal com (mm)",
                "com (mm)",
                "principal inertias (kg·m²)",
            ),
            rows,
        ),
        "",
        "## Sensor bias and drift",
        "",
        "Bias at each session's midpoint (with any constant weight the sensor cannot tell "
        "from it).",
        "",
        md_table(
            ("session", "quantity", *CHANNELS),
            [
                r
                for s in ident.sessions
                for r in ((s.name, "bias", *s.bias_mid), (s.name, "drift /s", *s.drift))
            ],
        ),
        "",
    ]
    if ident.warnings or notes:
        out += ["## Warnings", ""] + [f"- {w}" for w in [*ident.warnings, *notes]] + [""]
    if ident.notes:
        out += ["## Notes", ""] + [f"- {n}" for n in ident.notes] + [""]
    return "\n".join(out)


def _mm(c: np.ndarray) -> str:
    return "(" + ", ".join(f"{1e3 * float(x):.2f}" for x in c) + ")"


def write_identification(ident: Identification, urdf_out: Path) -> tuple[list[Path], list[str]]:
    """Write ``urdf_out``, ``<stem>.params.csv`` and ``<stem>.md`` beside it.

    Returns the paths written and the URDF writer's notes.
    """
    text, notes = identified_urdf(ident.nominal, ident.pi, ident.fitted_bodies)
    stem = urdf_out.with_suffix("")
    csv, md = stem.with_name(stem.name + ".params.csv"), stem.with_name(stem.name + ".md")
    write_text(urdf_out, text)
    write_csv(params_frame(ident), csv)
    write_text(md, render(ident, urdf_out.name, notes))
    return [urdf_out, csv, md], notes
