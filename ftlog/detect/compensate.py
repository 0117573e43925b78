"""Compensation (Eq. 33): external = measured − predicted − sensor bias.

The bias (tare) is estimated where the robot is at rest and free. By default every rest
window of the session is used and the bias is interpolated linearly in time between them
(constant before the first and after the last), which follows a slow drift; with one window
(or ``mode="first"``, the paper's single tare) it is constant. A window can also be given.

Rest windows are the strongest evidence but not the only one: where the session moves for
longer than ``KNOT_S`` without resting (or never rests), the bias is also taken in the
collision-free frames of the motion, as the median residual of every ``KNOT_S`` stretch
(robust to what contacts the detection missed), so that a strain gauge's thermal drift is
followed through a long session of continuous motion. Those knots carry the model's error
averaged over the stretch as well: with an exact model they are the bias, with an inexact
one they take out the error's mean too.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.events import thin, true_runs
from ftlog.errors import AnalysisError
from ftlog.parallel import run_blocks
from ftlog.rows import finite_rows, rows_within

__all__ = [
    "KNOT_S",
    "MIN_KNOT_FRAMES",
    "SUBTRACT_ROWS",
    "BiasEstimate",
    "at_rest",
    "estimate_bias",
    "motion_knots",
    "rest_windows",
    "split_windows",
    "windows_of_runs",
]

F64 = NDArray[np.float64]


#: rows of :meth:`BiasEstimate.subtract_from`'s blocks (on threads)
SUBTRACT_ROWS = 1 << 16


@dataclass(frozen=True)
class BiasEstimate:
    """The tare windows used and the bias at each.

    Attributes
    ----------
    windows_ns : list of (int, int)
        Half-open ``[start, end)`` windows, ns.
    values : ndarray, shape (W, 6)
        Median of measured − predicted in each window.
    mode : str
        ``interpolated`` (several windows), ``single`` (one), ``given`` (the user's window)
        ``median`` (no rest window: whole-session median, a fallback), ``tracked`` (rest
        windows and knots in long stretches of motion, see :func:`motion_knots`) or
        ``identified`` (the bias and linear drift identified with the robot, see
        :mod:`ftlog.identification`).
    """

    windows_ns: list[tuple[int, int]]
    values: F64
    mode: str
    notes: list[str] = field(default_factory=list)
    n_rest: int = -1  # ``tracked``: how many of the windows are rest windows (the others: motion)
    drift_n_per_min: float = float("nan")  # ``tracked``: |ΔF| first to last knot per minute

    def at(self, t_ns: NDArray[np.int64]) -> F64:
        """Bias at times ``t_ns`` (N,): shape (N, 6)."""
        return self.subtract_from(np.zeros((len(t_ns), 6)), t_ns, sign=-1.0)

    def subtract_from(
        self,
        residual: F64,
        t_ns: NDArray[np.int64],
        out: F64 | None = None,
        sign: float = 1.0,
        origin_ns: int | None = None,
    ) -> F64:
        """``residual − sign · bias(t)`` for ``residual`` (N, 6), column by column (no (N, 6)
        temporary); into ``out`` (may be ``residual`` itself). Times are taken from
        ``origin_ns`` (default ``t_ns[0]``; a block of a session passes the session's)."""
        out = np.empty_like(residual) if out is None else out
        if len(self.values) == 1:
            np.subtract(residual, sign * self.values[0], out=out)
            return out
        centers = np.array([(a + b) / 2 for a, b in self.windows_ns], dtype=np.float64)
        t0 = int(t_ns[0]) if origin_ns is None else origin_ns
        c = centers - float(t0)

        def rows(s: int) -> None:  # a block of rows, every column
            e = min(len(residual), s + SUBTRACT_ROWS)
            x = (t_ns[s:e] - t0).astype(np.float64)
            for i in range(6):
                bias = sign * np.interp(x, c, self.values[:, i])
                np.subtract(residual[s:e, i], bias, out=out[s:e, i])

        run_blocks(rows, range(0, len(residual), SUBTRACT_ROWS))
        return out


def rest_windows(
    t_ns: NDArray[np.int64],
    dq: F64,
    ddq: F64,
    valid: NDArray[np.bool_],
    min_s: float = 0.5,
    v_max: float = 0.02,
    a_max: float = 0.1,
) -> list[tuple[int, int]]:
    """Half-open index windows ``[i, j)`` of at least ``min_s`` where every joint is at rest.

    Parameters
    ----------
    t_ns : (N,) ; dq, ddq : (N, J) ; valid : (N,)
    v_max, a_max : rest thresholds, rad/s (m/s) and rad/s² (m/s²)
    """
    starts, ends = true_runs(at_rest(dq, ddq, valid, v_max, a_max))
    return windows_of_runs(t_ns, starts, ends, min_s)


def at_rest(
    dq: F64, ddq: F64, valid: NDArray[np.bool_], v_max: float = 0.02, a_max: float = 0.1
) -> NDArray[np.bool_]:
    """Frames (N,) where every joint is at rest (``dq``, ``ddq`` (N, J))."""
    out: NDArray[np.bool_] = valid & rows_within(dq, v_max) & rows_within(ddq, a_max)
    return out


def windows_of_runs(
    t_ns: Any, starts: NDArray[np.intp], ends: NDArray[np.intp], min_s: float = 0.5
) -> list[tuple[int, int]]:
    """The runs ``[starts, ends)`` of rest frames that are rest windows: two frames or more
    and ``min_s`` long (``t_ns``: the stamps, an array or a column read on demand)."""
    keep = ends - starts >= 2  # runs are many where the velocity noise crosses v_max
    starts, ends = starts[keep], ends[keep]
    keep = (t_ns[ends - 1] - t_ns[starts]) >= min_s * 1e9
    return [(int(a), int(b)) for a, b in zip(starts[keep], ends[keep], strict=True)]


def split_windows(
    windows: list[tuple[int, int]], t_ns: NDArray[np.int64], max_s: float = 2.0
) -> list[tuple[int, int]]:
    """Cut index windows longer than ``max_s`` into equal pieces of at most ``max_s``, so that
    a long rest still follows a drift."""
    out = []
    for a, b in windows:
        span = (t_ns[b - 1] - t_ns[a]) * 1e-9
        k = max(1, int(np.ceil(span / max_s)))
        edges = np.linspace(a, b, k + 1).round().astype(int)
        out += [(int(x), int(y)) for x, y in itertools.pairwise(edges) if y > x]
    return out


KNOT_S = 15.0  # a knot of the tracked bias at least every this many seconds of motion
MIN_KNOT_FRAMES = 100


def motion_knots(
    t_ns: NDArray[np.int64],
    windows: list[tuple[int, int]],
    ok: NDArray[np.bool_],
    knot_s: float = KNOT_S,
) -> list[tuple[int, int]]:
    """Index windows ``[i, j)`` of about ``knot_s`` covering the stretches longer than
    1.5 ``knot_s`` that hold no rest window (the session's start and end included), each
    with at least ``MIN_KNOT_FRAMES`` usable (``ok``) frames."""
    if len(t_ns) < 2:
        return []
    bounds = [(0, 0), *sorted(windows), (len(t_ns), len(t_ns))]
    out: list[tuple[int, int]] = []
    step = int(knot_s * 1e9)
    for (_, a), (b, _) in itertools.pairwise(bounds):
        if b <= a:
            continue
        span = int(t_ns[b - 1] - t_ns[a])
        if span < 1.5 * step:
            continue
        k = max(1, round(span / step))
        edges = t_ns.searchsorted(t_ns[a] + np.linspace(0, span, k + 1).astype(np.int64))
        edges[-1] = b
        for x, y in itertools.pairwise(edges):
            if int(ok[x:y].sum()) >= MIN_KNOT_FRAMES:
                out.append((int(x), int(y)))
    return out


def estimate_bias(
    t_ns: NDArray[np.int64],
    residual: F64,
    windows: list[tuple[int, int]],
    mode: str = "interpolated",
    valid: NDArray[np.bool_] | None = None,
    free: NDArray[np.bool_] | None = None,
    min_free: int = 50,
    knot_s: float | None = KNOT_S,
) -> BiasEstimate:
    """Bias from ``residual = measured − predicted`` (N, 6) over index ``windows``.

    ``free`` (N,) marks the frames known to be free of contact: a window's bias is the median
    over its free frames, and a window with fewer than ``min_free`` of them is not used.
    In ``interpolated`` mode, stretches of motion longer than 1.5 ``knot_s`` without a rest
    window get knots of their own from their free frames (:func:`motion_knots`; ``None``:
    rest windows only).
    """
    if mode not in ("interpolated", "first", "given"):
        raise AnalysisError(f"unknown bias mode {mode!r}")
    notes: list[str] = []
    ok_all = valid if valid is not None else np.ones(len(t_ns), bool)
    if free is not None:
        ok_all = ok_all & free
    if mode == "interpolated" and knot_s is not None:
        usable = [(a, b) for a, b in windows if int(ok_all[a:b].sum()) >= min_free]
        knots = motion_knots(t_ns, usable or windows, ok_all, knot_s)
        if knots:
            return _tracked(t_ns, residual, usable, knots, ok_all, notes)
    if not windows:
        ok = valid if valid is not None else np.ones(len(t_ns), bool)
        if not ok.any():
            raise AnalysisError("no valid frame to estimate the sensor bias from")
        notes.append(
            "no rest window found: the bias is the median residual of the whole "
            "session (give a tare window with --bias-window)"
        )
        idx = thin(np.flatnonzero(ok))  # a median needs no more rows
        return BiasEstimate(
            [(int(t_ns[0]), int(t_ns[-1]) + 1)],
            np.median(residual[idx], axis=0)[None],
            "median",
            notes,
        )
    if free is not None:
        windows = [(a, b) for a, b in windows if int(free[a:b].sum()) >= min_free] or windows
    use = windows[:1] if mode in ("first", "given") else windows
    vals = np.stack(
        [
            np.nanmedian(
                residual[a:b][free[a:b]]
                if free is not None and free[a:b].sum() >= min_free
                else residual[a:b],
                axis=0,
            )
            for a, b in use
        ]
    )
    wins = [(int(t_ns[a]), int(t_ns[b - 1]) + 1) for a, b in use]
    used = "interpolated" if len(use) > 1 else ("given" if mode == "given" else "single")
    return BiasEstimate(wins, vals, used, notes)


def _tracked(
    t_ns: NDArray[np.int64],
    residual: F64,
    rest: list[tuple[int, int]],
    knots: list[tuple[int, int]],
    ok: NDArray[np.bool_],
    notes: list[str],
) -> BiasEstimate:
    """The bias at every rest window and at every knot of motion, sorted in time."""
    parts = sorted(rest + knots)
    vals = []
    for a, b in parts:
        sel = ok[a:b]
        rows = residual[a:b][sel] if int(sel.sum()) >= MIN_KNOT_FRAMES // 2 else residual[a:b]
        rows = thin(rows, 4_000)  # a median of 4000 frames: σ/50 of the noise
        fin = finite_rows(rows)
        vals.append(np.median(rows if fin.all() else rows[fin], axis=0))
    values = np.stack(vals)
    wins = [(int(t_ns[a]), int(t_ns[b - 1]) + 1) for a, b in parts]
    centres = [(a + b) / 2 for a, b in wins]
    span_min = max((centres[-1] - centres[0]) * 1e-9 / 60.0, 1e-9)
    drift = (values[-1, :3] - values[0, :3]) / span_min if len(values) > 1 else np.zeros(3)
    if not rest:
        notes.append(
            "no rest window: the bias is tracked through the motion's collision-free frames"
        )
    return BiasEstimate(
        wins,
        values,
        "tracked",
        notes,
        n_rest=len(rest),
        drift_n_per_min=float(np.linalg.norm(drift)),
    )
