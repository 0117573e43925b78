"""An evenly spread sample of a long session's raw streams, kept while its blocks are read.

Identification wants windows of the raw wrench and joint streams (it filters the joints its
own way, :func:`ftlog.identification.identification_frames`) spread over the whole session,
whose length is not known while it is read. :class:`SpreadSample` keeps windows of
``window_s`` seconds every ``spacing_s`` seconds from the session's start; when more than
``most`` would be kept it drops every other one and doubles the spacing. At any moment the
windows are evenly spread over what has been read, and at most ``most`` of them are held.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ftlog.io.recording import JointStream, Recording, WrenchStream

F64 = NDArray[np.float64]


@dataclass
class _Piece:
    t_w: NDArray[np.int64]
    wrench: F64
    t_j: NDArray[np.int64]
    q: F64
    dq: F64


@dataclass
class SpreadSample:
    """Windows ``[t0 + j·spacing, t0 + j·spacing + window)`` (ns), ``j = 0, 1, …``, of the
    streams offered block by block (in time order), for the model's ``joint_names``."""

    t0_ns: int
    window_s: float
    most: int
    joint_names: list[str]
    spacing_s: float = 0.0
    pieces: dict[int, list[_Piece]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.spacing_s = self.spacing_s or self.window_s

    def _starts(self, lo_ns: int, hi_ns: int) -> list[int]:
        """Indices of the windows that overlap ``[lo_ns, hi_ns)``."""
        d, w = int(self.spacing_s * 1e9), int(self.window_s * 1e9)
        first = max(0, (lo_ns - self.t0_ns - w) // d + 1)
        last = (hi_ns - 1 - self.t0_ns) // d
        return [j for j in range(int(first), int(last) + 1) if j >= 0]

    def offer(self, rec: Recording, lo_ns: int, hi_ns: int) -> None:
        """Keep what of ``rec``'s streams within ``[lo_ns, hi_ns)`` (a block's own rows, not
        its margins) falls in a window; the blocks come in time order."""
        hi_ns = min(hi_ns, rec.end_ns + 1)  # the last block's end is open
        while (starts := self._starts(lo_ns, hi_ns)) and starts[-1] >= self.most:
            # one window more than may be held: every other one goes, the spacing doubles
            self.pieces = {k // 2: v for k, v in self.pieces.items() if k % 2 == 0}
            self.spacing_s *= 2
        for j in starts:
            self._keep(j, rec, lo_ns, hi_ns)

    def _keep(self, j: int, rec: Recording, lo_ns: int, hi_ns: int) -> None:
        a = self.t0_ns + int(j * self.spacing_s * 1e9)
        lo, hi = max(lo_ns, a), min(hi_ns, a + int(self.window_s * 1e9))
        if hi <= lo:
            return
        w, jt = rec.wrench, rec.joints
        wa, wb = np.searchsorted(w.t_ns, [lo, hi])
        ja, jb = np.searchsorted(jt.t_ns, [lo, hi])
        q, dq, _ = jt.matrices(self.joint_names)
        piece = _Piece(
            w.t_ns[wa:wb].copy(),
            w.wrench[wa:wb].copy(),
            jt.t_ns[ja:jb].copy(),
            q[ja:jb].copy(),
            dq[ja:jb].copy(),
        )
        self.pieces.setdefault(j, []).append(piece)

    def recordings(self, like: Recording) -> list[Recording]:
        """Each window's streams as a recording (``like``'s topics, frame and metadata)."""
        out = []
        for j in sorted(self.pieces):
            parts = self.pieces[j]
            t_w = np.concatenate([p.t_w for p in parts])
            t_j = np.concatenate([p.t_j for p in parts])
            if t_w.size < 2 or t_j.size < 4:
                continue
            wrench = WrenchStream(
                like.wrench.topic,
                like.wrench.frame_id,
                t_w,
                np.concatenate([p.wrench for p in parts]),
            )
            joints = JointStream(
                like.joints.topic,
                t_j,
                list(self.joint_names),
                np.concatenate([p.q for p in parts]),
                np.concatenate([p.dq for p in parts]),
            )
            out.append(replace(like, wrench=wrench, joints=joints))
        return out
