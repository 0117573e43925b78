"""CSV and parquet tables of an analysis: ``events.csv``, ``errors.csv``, ``frames.parquet``,
``tracks.parquet`` (when a contact slides).

Column layouts are documented in ``schemas/events.json``, ``schemas/errors.json``,
``schemas/frame_table.json`` and ``schemas/tracks.json``. Missing values (an unlocalized
point, a missed contact) are empty cells, never NaN.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from ftlog.engine.result import Analysis
from ftlog.engine.view import frame_columns
from ftlog.export.atomic import atomic_path

__all__ = [
    "STATISTICS",
    "WRENCH",
    "errors_frame",
    "events_frame",
    "frame_table",
    "tracks_frame",
    "write_columns_parquet",
    "write_csv",
    "write_parquet",
    "write_parquet_batches",
]

WRENCH = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")


def _f(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def events_frame(a: Analysis) -> pl.DataFrame:
    """One row per detected event (``schemas/events.json``)."""
    rows: list[dict[str, Any]] = []
    for ev in a.localization.events:
        loc = ev.loc
        ru = loc.runner_up
        row: dict[str, Any] = {
            "event_id": ev.event_id,
            "t_start_ns": ev.t_start_ns,
            "t_end_ns": ev.t_end_ns,
            "t_peak_ns": ev.t_peak_ns,
            "duration_s": (ev.t_end_ns - ev.t_start_ns) * 1e-9,
            "peak_force_n": ev.peak_force_n,
        }
        for name, v in zip(WRENCH, np.concatenate((ev.force, ev.moment)), strict=True):
            row[name] = float(v)
        for name, v in zip(("px_m", "py_m", "pz_m"), loc.p_sensor, strict=True):
            row[name] = _f(v)
        row["link"] = loc.link
        for name, v in zip(("link_px_m", "link_py_m", "link_pz_m"), loc.p_link, strict=True):
            row[name] = _f(v)
        row.update(
            {
                "residual_m": _f(loc.residual_m),
                "cond": _f(loc.cond),
                "sigma_m": _f(loc.sigma_m),
                "r95_m": _f(loc.r95_m),
                "link_share": _f(loc.share),
                "on_surface": loc.on_surface,
                "runner_up_link": ru.link if ru is not None else None,
                "runner_up_px_m": _f(ru.p_link[0]) if ru is not None else None,
                "runner_up_py_m": _f(ru.p_link[1]) if ru is not None else None,
                "runner_up_pz_m": _f(ru.p_link[2]) if ru is not None else None,
                "runner_up_share": _f(ru.share) if ru is not None else None,
                "n_frames": loc.n_frames,
                "localized": loc.localized,
                "touches_gap": ev.touches_gap,
                "slides": bool(loc.track),
                "note": loc.reason or loc.note,
            }
        )
        rows.append(row)
    schema = {
        "event_id": pl.Int64,
        "t_start_ns": pl.Int64,
        "t_end_ns": pl.Int64,
        "t_peak_ns": pl.Int64,
        "duration_s": pl.Float64,
        "peak_force_n": pl.Float64,
        **{w: pl.Float64 for w in WRENCH},
        "px_m": pl.Float64,
        "py_m": pl.Float64,
        "pz_m": pl.Float64,
        "link": pl.String,
        "link_px_m": pl.Float64,
        "link_py_m": pl.Float64,
        "link_pz_m": pl.Float64,
        "residual_m": pl.Float64,
        "cond": pl.Float64,
        "sigma_m": pl.Float64,
        "r95_m": pl.Float64,
        "link_share": pl.Float64,
        "on_surface": pl.Boolean,
        "runner_up_link": pl.String,
        "runner_up_px_m": pl.Float64,
        "runner_up_py_m": pl.Float64,
        "runner_up_pz_m": pl.Float64,
        "runner_up_share": pl.Float64,
        "n_frames": pl.Int64,
        "localized": pl.Boolean,
        "touches_gap": pl.Boolean,
        "slides": pl.Boolean,
        "note": pl.String,
    }
    return pl.DataFrame(rows, schema=schema, orient="row")


def tracks_frame(a: Analysis) -> pl.DataFrame | None:
    """One row per window of each sliding contact (``schemas/tracks.json``); None when no
    contact slides."""
    rows = [
        {
            "event_id": ev.event_id,
            "window": tp.window,
            "t_ns": tp.t_ns,
            "link": tp.link,
            **dict(
                zip(("link_px_m", "link_py_m", "link_pz_m"), map(float, tp.p_link), strict=True)
            ),
            **dict(zip(("px_m", "py_m", "pz_m"), map(float, tp.p_sensor), strict=True)),
            "r95_m": _f(tp.r95_m),
        }
        for ev in a.localization.events
        for tp in ev.loc.track
    ]
    if not rows:
        return None
    schema = {
        "event_id": pl.Int64,
        "window": pl.Int64,
        "t_ns": pl.Int64,
        "link": pl.String,
        "link_px_m": pl.Float64,
        "link_py_m": pl.Float64,
        "link_pz_m": pl.Float64,
        "px_m": pl.Float64,
        "py_m": pl.Float64,
        "pz_m": pl.Float64,
        "r95_m": pl.Float64,
    }
    return pl.DataFrame(rows, schema=schema, orient="row")


def write_parquet(df: pl.DataFrame, path: Path) -> None:
    """``df`` as a parquet file at ``path``, atomically."""
    with atomic_path(path) as tmp:
        df.write_parquet(tmp)


def errors_frame(a: Analysis) -> pl.DataFrame | None:
    """One row per ground-truth contact (``schemas/errors.json``), or None without truth."""
    if a.scores.score is None:
        return None
    rows = []
    for c in a.scores.score.contacts:
        t = c.truth
        e = c.errors
        ev = a.localization.events[c.event_id] if c.event_id is not None else None
        rows.append(
            {
                "contact_id": t["id"],
                "link_true": t["link"],
                "t_peak_ns": t["t_peak_ns"],
                "force_true_n": t["peak_force_n"],
                "detected": c.event_id is not None,
                "event_id": c.event_id,
                "link_est": ev.loc.link if ev is not None else None,
                "link_ok": c.link_ok,
                "force_est_n": ev.peak_force_n if ev is not None else None,
                "force_pct": e.force_pct if e else None,
                "pos_err_m": e.pos_err_m if e else None,
                "pos_err_pct": e.pos_err_pct if e else None,
                "pos_pct_paper": e.pos_pct if e else None,
                "dpx_m": float(e.pos_abs_m[0]) if e else None,
                "dpy_m": float(e.pos_abs_m[1]) if e else None,
                "dpz_m": float(e.pos_abs_m[2]) if e else None,
                "dfx_n": float(e.force_abs_n[0]) if e else None,
                "dfy_n": float(e.force_abs_n[1]) if e else None,
                "dfz_n": float(e.force_abs_n[2]) if e else None,
                "distance_m": float(np.linalg.norm(t["p_sensor_m"])),
            }
        )
    schema = {
        "contact_id": pl.Int64,
        "link_true": pl.String,
        "t_peak_ns": pl.Int64,
        "force_true_n": pl.Float64,
        "detected": pl.Boolean,
        "event_id": pl.Int64,
        "link_est": pl.String,
        "link_ok": pl.Boolean,
        "force_est_n": pl.Float64,
        "force_pct": pl.Float64,
        "pos_err_m": pl.Float64,
        "pos_err_pct": pl.Float64,
        "pos_pct_paper": pl.Float64,
        "dpx_m": pl.Float64,
        "dpy_m": pl.Float64,
        "dpz_m": pl.Float64,
        "dfx_n": pl.Float64,
        "dfy_n": pl.Float64,
        "dfz_n": pl.Float64,
        "distance_m": pl.Float64,
    }
    return pl.DataFrame(rows, schema=schema, orient="row")


def frame_table(a: Analysis) -> dict[str, Any]:
    """The full frame table's columns (``schemas/frame_table.json``), as array views."""
    return frame_columns(
        a.timeline.frames, a.compensation.predicted, a.compensation.external, a.detection.in_contact
    )


#: the columns whose row groups carry min/max statistics: a time range, valid frames and
#: contacts select row groups by them; a force's range in 131 k frames selects none
STATISTICS = ("t_ns", "valid", "in_contact")


def write_columns_parquet(cols: dict[str, Any], path: Path, rows: int = 131_072) -> None:
    """Write columns of equal length as LZ4 parquet, atomically, one row group of ``rows``
    at a time (memory stays at one row group, whatever the session's length)."""
    n = len(next(iter(cols.values())))
    write_parquet_batches(
        ({k: v[s : s + rows] for k, v in cols.items()} for s in range(0, max(n, 1), rows)), path
    )


def write_parquet_batches(batches: Iterable[dict[str, Any]], path: Path) -> None:
    """Write batches of columns (the same names and types in each) as LZ4 parquet,
    atomically, a row group a batch: memory holds one batch at a time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    it = iter(batches)
    first = next(it)
    cols = first
    # columns required (numpy arrays hold no nulls: a missing value is NaN), so that no
    # definition levels are encoded: 30 % of the write's CPU on the benchmark session
    schema = pa.schema(
        [pa.field(k, pa.from_numpy_dtype(np.asarray(v).dtype), False) for k, v in cols.items()]
    )
    # no dictionaries (measured values are all distinct: trying one costs 6× the write) and
    # byte-stream-split numbers (the compressor then finds the slowly changing high bytes: 20 %
    # smaller). LZ4: on measured signals (noise in the low bytes) zstd saves 2.5 % of the
    # size for 30 % more time. Statistics only where they let a reader skip row groups
    # (STATISTICS): every column's took 13 % of the write.
    split = [k for k, v in cols.items() if np.asarray(v).dtype.kind in "fi"]
    with (
        atomic_path(path) as tmp,
        pq.ParquetWriter(
            tmp,
            schema,
            compression="lz4",
            use_dictionary=False,
            use_byte_stream_split=split,
            write_statistics=[k for k in STATISTICS if k in cols],
        ) as w,
    ):
        for cols in itertools.chain([first], it):
            batch = pa.record_batch(
                [pa.array(np.ascontiguousarray(v)) for v in cols.values()], schema=schema
            )
            w.write_batch(batch)


def write_csv(df: pl.DataFrame, path: Path) -> None:
    """Write ``df`` as CSV atomically."""
    with atomic_path(path) as tmp:
        df.write_csv(tmp, float_precision=9)
