"""The frame table: one row per wrench sample, joint states aligned to the wrench clock.

Joint positions (and velocities, where the messages carry them) are interpolated linearly
onto the wrench stamps, never across a gap of more than ``gap_periods`` joint periods and
never beyond the first or last joint sample: such rows keep their measured wrench, get NaN
joint states and ``valid = False``.

Accelerations are never recorded. They are estimated by a centred Savitzky–Golay filter
(second derivative, polynomial order 3) on the joint positions resampled to a uniform grid at
the median joint period, one segment between gaps at a time: positions are the most precise
signal an encoder gives (2^-20 rev quantization ≈ 1.7e-6 rad RMS, against ~2e-3 rad/s noise on
a reported velocity). The filter is symmetric, so its delay is zero (the analysis is offline);
its noise gain is reported as ``AccelFilter.noise_gain`` (rad/s² per rad of position noise).
Velocities missing from the messages come from the same filter's first derivative.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import partial

import numpy as np
import polars as pl
from numpy.typing import NDArray

from ftlog.errors import ReaderError
from ftlog.io.recording import JointStream, WrenchStream
from ftlog.io.savgol import savgol_coeffs, savgol_filter
from ftlog.parallel import block_size, run_blocks

WRENCH_COLS = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")


@dataclass(frozen=True)
class AccelFilter:
    """The acceleration estimator's settings and its figures of merit."""

    window_s: float = 0.1
    polyorder: int = 3
    window: int = 0  # samples, set from the joint period
    period_s: float = 0.0
    noise_gain: float = 0.0  # std of ddq per unit std of white position noise, 1/s²
    delay_s: float = 0.0


@dataclass
class Frames:
    """Numpy view of the frame table (see ``schemas/frame_table.json``).

    Attributes
    ----------
    t_ns : ndarray, shape (N,), int64
    wrench : ndarray, shape (N, 6)
        Measured, sensor frame.
    q, dq, ddq : ndarray, shape (N, J)
        Joint states on the wrench clock, NaN where ``valid`` is False.
    valid : ndarray, shape (N,), bool
        The joint state is known (interpolated inside a sampled interval).
    """

    joint_names: list[str]
    t_ns: NDArray[np.int64]
    wrench: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    ddq: NDArray[np.float64]
    valid: NDArray[np.bool_]
    accel: AccelFilter
    velocity_source: str
    joint_period_s: float
    n_gaps: int

    def to_polars(self, extra: dict[str, NDArray[np.generic]] | None = None) -> pl.DataFrame:
        """The frame table as a polars DataFrame (SI units in every column)."""
        return pl.DataFrame(self.columns(extra))

    def columns(
        self, extra: dict[str, NDArray[np.generic]] | None = None
    ) -> dict[str, NDArray[np.generic]]:
        """The frame table's columns by name, as views of the arrays (no copy)."""
        cols: dict[str, NDArray[np.generic]] = {"t_ns": self.t_ns}
        for i, c in enumerate(WRENCH_COLS):
            cols[c] = self.wrench[:, i]
        for prefix, arr in (("q_", self.q), ("dq_", self.dq), ("ddq_", self.ddq)):
            for i, j in enumerate(self.joint_names):
                cols[prefix + j] = arr[:, i]
        cols["valid"] = self.valid
        if extra:
            cols.update(extra)
        return cols


INTERP_BLOCKS = (8192, 32_768)  # rows per block on one thread (cache-sized), on several


def _weights(
    t: NDArray[np.int64] | NDArray[np.float64],
    t_out: NDArray[np.int64],
    period: float | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Interpolation indices ``k`` and weights ``w`` (len(t_out),): ``y(t_out) = y[k-1] (1-w)
    + y[k] w``. A uniform ``t`` (``period`` given) needs no search."""
    if period is not None:
        k = np.floor((t_out - t[0]) / period).astype(np.intp) + 1
        np.clip(k, 1, len(t) - 1, out=k)
    else:
        k = np.clip(np.searchsorted(t, t_out, side="right"), 1, len(t) - 1)
    w = (t_out - t[k - 1]) / (t[k] - t[k - 1]).astype(np.float64)
    return k, w


def _apply(
    y: NDArray[np.float64],
    k: NDArray[np.intp],
    w: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """``out = y[k-1] + w (y[k] - y[k-1])`` for the rows of ``y`` (M, J) (row-major), into
    ``out`` (n, J) (contiguous). ``take`` with ``clip`` (k is in range): fancy indexing
    would cost twice as much."""
    km = k - 1
    np.take(y, km, axis=0, out=out, mode="clip")
    step = np.take(y, k, axis=0, mode="clip")
    step -= out
    step *= w[:, None]
    out += step


class _Segment:
    """One gap-free stretch of joint samples: its positions on a uniform grid (for the filter)
    and, once filtered, everything put onto the wrench clock. Both go block by block, and the
    blocks are independent (threads may share them)."""

    def __init__(
        self,
        q_j: NDArray[np.float64],
        dq_j: NDArray[np.float64],
        ts: NDArray[np.int64],
        tu: NDArray[np.float64],
        period_ns: float,
    ) -> None:
        # row-major: the interpolation takes whole rows (the decoder's arrays are by column)
        q_j, dq_j = np.ascontiguousarray(q_j), np.ascontiguousarray(dq_j)
        self.q_j, self.dq_j, self.ts, self.tu, self.period_ns = q_j, dq_j, ts, tu, period_ns
        self.block = block_size(*INTERP_BLOCKS)
        self.qu = np.empty((len(tu), q_j.shape[1]))
        self.acc = self.qu
        self.vel_u: NDArray[np.float64] | None = None  # None: the messages' velocities

    def filtered(self, acc: NDArray[np.float64], vel_u: NDArray[np.float64] | None) -> None:
        """Set the filter's accelerations (and velocities, when the messages have none)."""
        self.acc, self.vel_u = acc, vel_u

    def to_grid(self, u0: int) -> None:
        """Rows ``[u0, u0 + self.block)`` of the positions on the uniform grid."""
        u1 = min(len(self.tu), u0 + self.block)
        t = self.tu[u0:u1]
        _apply(self.q_j, *_weights(self.ts, t), self.qu[u0:u1])  # type: ignore[arg-type]

    def onto(
        self,
        tw: NDArray[np.int64],
        hi: int,
        q: NDArray[np.float64],
        dq: NDArray[np.float64],
        ddq: NDArray[np.float64],
        s0: int,
    ) -> None:
        """Rows ``[s0, min(hi, s0 + self.block))`` of ``q``, ``dq`` and ``ddq``."""
        s1 = min(hi, s0 + self.block)
        t_blk = tw[s0:s1]
        if len(self.ts) > 1:
            kj, wj = _weights(self.ts, t_blk)
            _apply(self.q_j, kj, wj, q[s0:s1])
            if self.vel_u is None:
                _apply(self.dq_j, kj, wj, dq[s0:s1])
        else:
            q[s0:s1] = self.q_j[0]
            dq[s0:s1] = self.dq_j[0]
        if len(self.tu) > 1:
            ku, wu = _weights(self.tu, t_blk, self.period_ns)
            _apply(self.acc, ku, wu, ddq[s0:s1])
            if self.vel_u is not None:
                _apply(self.vel_u, ku, wu, dq[s0:s1])
        else:
            ddq[s0:s1] = self.acc[0]
            if self.vel_u is not None:
                dq[s0:s1] = self.vel_u[0]


def _odd_window(window_s: float, period_s: float, polyorder: int) -> int:
    n = round(window_s / period_s)
    n += 1 - n % 2
    return max(n, polyorder + 2 + (polyorder % 2))


def _segments(t: NDArray[np.int64], max_gap_ns: float) -> list[tuple[int, int]]:
    cuts = np.flatnonzero(np.diff(t) > max_gap_ns) + 1
    bounds = np.concatenate(([0], cuts, [len(t)]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


def build_frames(
    wrench: WrenchStream,
    joints: JointStream,
    joint_names: list[str],
    gap_periods: float = 5.0,
    accel_window_s: float = 0.1,
    warnings: list[str] | None = None,
    accel_order: int = 3,
) -> Frames:
    """Align the joint stream to the wrench clock and estimate accelerations.

    Parameters
    ----------
    wrench, joints : the decoded streams
    joint_names : list of str
        The model's joints, in column order.
    gap_periods : float
        A joint-sample interval longer than this many median periods is a gap.
    accel_window_s : float
        Savitzky–Golay window, seconds.
    warnings : list of str, optional
        Appended to with one line per data problem.
    accel_order : int
        The filter's polynomial order (3, or 5 for less bias on fast motion at the price of
        a longer window for the same noise).
    """
    warn = warnings if warnings is not None else []
    q_j, dq_j, has_v = joints.matrices(joint_names)
    good = np.isfinite(q_j).all(1)
    if not good.all():
        warn.append(
            f"{joints.topic}: {int((~good).sum())} messages lack a joint or have bad "
            "arrays; dropped"
        )
    use_msg_v = bool(has_v[good].all())  # has_v: every velocity of the message is finite
    tj = joints.t_ns
    if not good.all():
        tj, q_j, dq_j = tj[good], q_j[good], dq_j[good]
    if tj.size < 4:
        raise ReaderError(f"{joints.topic}: fewer than four usable JointState messages")
    period_ns = float(np.median(np.diff(tj)))
    max_gap = gap_periods * period_ns
    segs = _segments(tj, max_gap)
    n_gaps = len(segs) - 1
    if n_gaps:
        warn.append(
            f"{joints.topic}: {n_gaps} gaps longer than {gap_periods:g} periods; "
            "frames inside them are not interpolated"
        )

    tw = wrench.t_ns
    n, nj = len(tw), len(joint_names)
    q = np.empty((n, nj))
    dq = np.empty((n, nj))
    ddq = np.empty((n, nj))
    valid = np.zeros(n, bool)
    p_s = period_ns * 1e-9
    window = _odd_window(accel_window_s, p_s, accel_order)
    for a, b in segs:
        ts = tj[a:b]
        if b - a < 2:
            continue
        lo = int(np.searchsorted(tw, ts[0], side="left"))
        hi = int(np.searchsorted(tw, ts[-1], side="right"))
        if hi <= lo:
            continue
        sel = slice(lo, hi)
        # the filter works on a uniform grid at the median period
        n_u = int((ts[-1] - ts[0]) // period_ns) + 1
        tu = ts[0] + np.arange(n_u) * period_ns
        seg = _Segment(q_j[a:b], dq_j[a:b], ts, tu, period_ns)
        run_blocks(seg.to_grid, range(0, n_u, seg.block))
        qu = seg.qu
        win = min(window, n_u - (1 - n_u % 2))
        if win > accel_order + 1:
            acc = savgol_filter(qu, win, accel_order, deriv=2, delta=p_s)
        else:
            acc = np.zeros_like(qu)
        vel_u: NDArray[np.float64] | None = None
        if not use_msg_v:
            vel_u = np.asarray(
                savgol_filter(qu, win, accel_order, deriv=1, delta=p_s)
                if win > accel_order + 1
                else np.gradient(qu, p_s, axis=0)
                if n_u > 1
                else qu * 0
            )
        # onto the wrench clock, a block of frames at a time (bounded temporaries)
        seg.filtered(acc, vel_u)
        run_blocks(partial(seg.onto, tw, hi, q, dq, ddq), range(lo, hi, seg.block))
        valid[sel] = True
    q[~valid] = np.nan
    dq[~valid] = np.nan
    ddq[~valid] = np.nan
    if not valid.any():
        raise ReaderError("no wrench sample falls inside the joint states' time range")
    # samples before the first or after the last joint state by less than a period are the
    # normal start-up offset of two streams; anything more is data the analysis cannot use
    edge = (tw < tj[0] - period_ns) | (tw > tj[-1] + period_ns)
    n_out = int((~valid & (edge | (tw >= tj[0]) & (tw <= tj[-1]))).sum())
    if n_out:
        warn.append(
            f"{n_out} wrench samples lie outside the joint states (before the first, "
            "after the last, or in a gap) and are not analyzed"
        )
    coeffs = savgol_coeffs(window, accel_order, deriv=2, delta=p_s)
    accel = AccelFilter(
        accel_window_s, accel_order, window, p_s, float(np.linalg.norm(coeffs)), 0.0
    )
    return Frames(
        list(joint_names),
        tw,
        wrench.wrench,
        q,
        dq,
        ddq,
        valid,
        accel,
        "message" if use_msg_v else "savitzky-golay",
        p_s,
        n_gaps,
    )
