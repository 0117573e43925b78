"""Continuous joints that a driver reports wrapped (Kinova's into [0, 2π), others' into
(−π, π]) made continuous again.

A URDF ``continuous`` joint turns without limit, and many drivers report its angle modulo
a turn: each time the joint passes the wrap, its position jumps by 2π between two messages,
which the acceleration filter takes for a blow of thousands of rad/s² (an inertial wrench
the robot never had, a false event at every pass). No joint turns half a revolution between
two messages (at 20 Hz that is 63 rad/s), so a step of more than π is a wrap and is taken
out (:func:`numpy.unwrap`), each joint over its own samples.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from ftlog.io.recording import JointStream

__all__ = ["TWO_PI", "unwrap_continuous"]

TWO_PI = 2.0 * math.pi


def unwrap_continuous(
    joints: JointStream,
    names: Iterable[str],
    carry: dict[str, tuple[int, float]] | None = None,
) -> dict[str, int]:
    """Take the wraps out of the positions of the joints ``names`` (in place).

    Parameters
    ----------
    joints : JointStream
        The stream; its ``position`` (M, U) columns of ``names`` are unwrapped.
    names : iterable of str
        The URDF's continuous joints (those the stream does not carry are skipped).
    carry : dict of str to (int, float), optional
        For a block of a long session: per joint, a stamp (ns) and the position there that
        the block before gave it; this block's positions are moved by whole turns to agree
        (the blocks overlap, so the stamp is in both). Updated to this block's last sample.

    Returns
    -------
    dict of str to int
        Per joint, the wraps taken out (in a block after the first: those after the stamp
        carried); joints without any are left out.
    """
    wraps: dict[str, int] = {}
    for name in names:
        if name not in joints.names:
            continue
        c = joints.names.index(name)
        rows = np.flatnonzero(np.isfinite(joints.position[:, c]))
        if rows.size == 0:
            continue
        x = joints.position[rows, c]
        t = joints.t_ns[rows]
        u = np.unwrap(x)
        jumps = np.abs(np.diff(x)) > math.pi
        if carry is not None and name in carry:
            t0, v0 = carry[name]
            jumps &= t[1:] > t0  # the block before counted those up to its last sample
            k = int(np.searchsorted(t, t0, side="right")) - 1
            if k >= 0:
                u += TWO_PI * round((v0 - u[k]) / TWO_PI)
        joints.position[rows, c] = u
        if carry is not None:
            carry[name] = (int(t[-1]), float(u[-1]))
        if jumps.any():
            wraps[name] = int(jumps.sum())
    return wraps
