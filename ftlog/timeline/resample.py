"""One gap-free segment of a time line resampled: its positions onto a uniform grid at the
time line's period (for the acceleration filter), and, once filtered, everything onto the
wrench clock. Linear interpolation, block by block (bounded temporaries; the blocks are
independent, threads may share them)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray

from ftlog.parallel import block_size, run_blocks


@dataclass
class JointStates:
    """Joint states on the wrench clock: ``q``, ``dq``, ``ddq``, each (N, J) (NaN where no
    joint state is known)."""

    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    ddq: NDArray[np.float64]

    @classmethod
    def empty(cls, n: int, nj: int) -> JointStates:
        """Uninitialised (N, J) arrays."""
        return cls(np.empty((n, nj)), np.empty((n, nj)), np.empty((n, nj)))

    @classmethod
    def held(cls, n: int, joint_names: list[str], fixed: dict[str, float]) -> JointStates:
        """The frame table's (N, J) states: the ``fixed`` joints held at their value (no
        velocity, no acceleration), the others not set yet."""
        out = cls.empty(n, len(joint_names))
        for c, j in enumerate(joint_names):
            if j in fixed:
                out.q[:, c], out.dq[:, c], out.ddq[:, c] = fixed[j], 0.0, 0.0
        return out

    def part(self, cols: list[int], alone: bool) -> JointStates:
        """Where a time line's columns ``cols`` are estimated: these very arrays when it is
        the only one and has every column (no copy), else new (N, len(cols)) ones."""
        if alone and cols == list(range(self.q.shape[1])):
            return self
        return JointStates.empty(self.q.shape[0], len(cols))

    def put(self, cols: list[int], part: JointStates) -> None:
        """Columns ``cols`` from :meth:`part`'s arrays (nothing when they are these)."""
        if part is not self:
            self.q[:, cols], self.dq[:, cols], self.ddq[:, cols] = part.q, part.dq, part.ddq


INTERP_BLOCKS = (8192, 32_768)  # rows per block on one thread (cache-sized), on several


def interp_weights(
    t: NDArray[np.int64] | NDArray[np.float64],
    t_out: NDArray[np.int64] | NDArray[np.float64],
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


def interp_rows(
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


def uniform_grid(ts: NDArray[np.int64], anchor_ns: int, period_ns: float) -> NDArray[np.float64]:
    """The instants (n_u,), ns, of the grid ``anchor_ns + k period_ns`` within
    ``[ts[0], ts[-1]]`` (empty when none is): a segment's grid starts at its first sample,
    or in a block of a long session at the session's segment's."""
    k0 = -(-int(ts[0] - anchor_ns) // round(period_ns)) if anchor_ns < ts[0] else 0
    while k0 > 0 and anchor_ns + (k0 - 1) * period_ns >= ts[0]:
        k0 -= 1
    while anchor_ns + k0 * period_ns < ts[0]:
        k0 += 1
    n_u = int((ts[-1] - anchor_ns) // period_ns) + 1 - k0
    return np.asarray(anchor_ns + (k0 + np.arange(max(n_u, 0))) * period_ns, np.float64)


class Segment:
    """One gap-free stretch of joint samples: its positions on a uniform grid (for the filter)
    and, once filtered, everything put onto the wrench clock.

    Attributes
    ----------
    q_j, dq_j : ndarray, shape (M, J)
        The samples' positions and velocities (row-major).
    ts : ndarray, shape (M,), int64
        Their stamps, ns.
    tu : ndarray, shape (n_u,), float64
        The uniform grid, ns (:func:`uniform_grid`).
    qu : ndarray, shape (n_u, J)
        The positions on it (:meth:`to_grid`).
    lo, hi : int
        The wrench samples within ``[ts[0], ts[-1]]``: rows ``[lo, hi)``.
    """

    def __init__(
        self,
        q_j: NDArray[np.float64],
        dq_j: NDArray[np.float64],
        ts: NDArray[np.int64],
        tu: NDArray[np.float64],
        period_ns: float,
        rows: tuple[int, int],
    ) -> None:
        # row-major: the interpolation takes whole rows (the decoder's arrays are by column)
        q_j, dq_j = np.ascontiguousarray(q_j), np.ascontiguousarray(dq_j)
        self.q_j, self.dq_j, self.ts, self.tu, self.period_ns = q_j, dq_j, ts, tu, period_ns
        self.lo, self.hi = rows
        self.block = block_size(*INTERP_BLOCKS)
        self.qu = np.empty((len(tu), q_j.shape[1]))
        self.acc = self.qu
        self.vel_u: NDArray[np.float64] | None = None  # None: the messages' velocities

    def to_grid(self, u0: int) -> None:
        """Rows ``[u0, u0 + self.block)`` of the positions on the uniform grid."""
        u1 = min(len(self.tu), u0 + self.block)
        t = self.tu[u0:u1]
        interp_rows(self.q_j, *interp_weights(self.ts, t), self.qu[u0:u1])

    def onto(self, tw: NDArray[np.int64], out: JointStates, s0: int) -> None:
        """Rows ``[s0, min(hi, s0 + self.block))`` of ``out``."""
        q, dq, ddq = out.q, out.dq, out.ddq
        s1 = min(self.hi, s0 + self.block)
        t_blk = tw[s0:s1]
        if len(self.ts) > 1:
            kj, wj = interp_weights(self.ts, t_blk)
            interp_rows(self.q_j, kj, wj, q[s0:s1])
            if self.vel_u is None:
                interp_rows(self.dq_j, kj, wj, dq[s0:s1])
        else:
            q[s0:s1] = self.q_j[0]
            dq[s0:s1] = self.dq_j[0]
        if len(self.tu) > 1:
            ku, wu = interp_weights(self.tu, t_blk, self.period_ns)
            interp_rows(self.acc, ku, wu, ddq[s0:s1])
            if self.vel_u is not None:
                interp_rows(self.vel_u, ku, wu, dq[s0:s1])
        else:
            ddq[s0:s1] = self.acc[0]
            if self.vel_u is not None:
                dq[s0:s1] = self.vel_u[0]

    def to_wrench_clock(
        self,
        acc: NDArray[np.float64],
        vel_u: NDArray[np.float64] | None,
        tw: NDArray[np.int64],
        out: JointStates,
    ) -> None:
        """Positions, velocities and the filter's accelerations (n_u, J) (and velocities,
        when the messages have none) onto the wrench stamps ``tw`` (N,): rows ``[lo, hi)``
        of ``out`` (N, J), a block of frames at a time."""
        self.acc, self.vel_u = acc, vel_u
        run_blocks(partial(self.onto, tw, out), range(self.lo, self.hi, self.block))


def segment_on_grid(
    ts: NDArray[np.int64],
    q_j: NDArray[np.float64],
    dq_j: NDArray[np.float64],
    anchor_ns: int,
    period_ns: float,
    tw: NDArray[np.int64],
) -> Segment | None:
    """A gap-free segment's samples (stamps ``ts`` (M,), states (M, J)) with its positions
    on its uniform grid from ``anchor_ns``; None when it has fewer than two samples, no
    wrench sample of ``tw`` (N,) falls within it, or no grid instant does."""
    if len(ts) < 2:
        return None
    lo = int(np.searchsorted(tw, ts[0], side="left"))
    hi = int(np.searchsorted(tw, ts[-1], side="right"))
    if hi <= lo:
        return None
    tu = uniform_grid(ts, anchor_ns, period_ns)
    if len(tu) < 1:
        return None
    seg = Segment(q_j, dq_j, ts, tu, period_ns, (lo, hi))
    run_blocks(seg.to_grid, range(0, len(tu), seg.block))
    return seg
