"""3-vector arithmetic on component arrays with constant folding.

A vector is a tuple of three components, each either a numpy array of shape (N,) (one value
per frame) or a Python float (the same for every frame). Zeros and ones are folded away, so
the recursion pays nothing for the zero velocity of a fixed base, the zeros of a diagonal
inertia or the ones of an axis-aligned joint: what remains is a few contiguous array
operations per non-trivial term.
"""

from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import NDArray

Scalar = Union[float, NDArray[np.float64]]  # noqa: UP007 - a runtime alias
V3 = tuple[Scalar, Scalar, Scalar]
ZERO: V3 = (0.0, 0.0, 0.0)


def _zero(x: Scalar) -> bool:
    return isinstance(x, float) and x == 0.0


def add(x: Scalar, y: Scalar) -> Scalar:
    if _zero(x):
        return y
    if _zero(y):
        return x
    return x + y


def sub(x: Scalar, y: Scalar) -> Scalar:
    if _zero(y):
        return x
    if _zero(x):
        return -y
    return x - y


def mul(x: Scalar, y: Scalar) -> Scalar:
    if isinstance(x, float):
        if x == 0.0:
            return 0.0
        if x == 1.0:
            return y
        if x == -1.0:
            return -y
    if isinstance(y, float):
        if y == 0.0:
            return 0.0
        if y == 1.0:
            return x
        if y == -1.0:
            return -x
    return x * y


def vadd(a: V3, b: V3) -> V3:
    return add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2])


def vscale(s: Scalar, a: V3) -> V3:
    return mul(s, a[0]), mul(s, a[1]), mul(s, a[2])


def cross(a: V3, b: V3) -> V3:
    return (
        sub(mul(a[1], b[2]), mul(a[2], b[1])),
        sub(mul(a[2], b[0]), mul(a[0], b[2])),
        sub(mul(a[0], b[1]), mul(a[1], b[0])),
    )


def clean(m: NDArray[np.float64], tol: float = 1e-14) -> list[list[float]]:
    """A constant matrix as Python floats, with entries within ``tol`` of 0 or ±1 made exact
    (so that they fold). Rotations built from rpy like ``(0, π/2, 0)`` become permutations."""
    out = []
    for row in np.atleast_2d(m):
        r = []
        for x in row:
            v = float(x)
            for exact in (0.0, 1.0, -1.0):
                if abs(v - exact) < tol:
                    v = exact
            r.append(v)
        out.append(r)
    return out


def const(v: NDArray[np.float64]) -> V3:
    """A constant vector (3,) as folded components."""
    c = clean(np.asarray(v, dtype=np.float64).reshape(1, 3))[0]
    return c[0], c[1], c[2]


def matvec(m: list[list[float]], v: V3) -> V3:
    """``m @ v`` for a constant (cleaned) 3×3 matrix."""
    return (
        add(add(mul(m[0][0], v[0]), mul(m[0][1], v[1])), mul(m[0][2], v[2])),
        add(add(mul(m[1][0], v[0]), mul(m[1][1], v[1])), mul(m[1][2], v[2])),
        add(add(mul(m[2][0], v[0]), mul(m[2][1], v[1])), mul(m[2][2], v[2])),
    )


def rotate(axis: V3, c: Scalar, s: Scalar, v: V3, inverse: bool = False) -> V3:
    """Rotate ``v`` about the constant unit ``axis`` by the angle whose cosine and sine are
    ``c`` and ``s`` (by minus that angle with ``inverse``): Rodrigues' formula, with the
    cheap special case of a coordinate axis."""
    ax = [abs(a) == 1.0 for a in axis]
    if any(ax):
        k = ax.index(True)
        sign = float(axis[k])
        ss = mul(-sign if inverse else sign, s)
        i, j = (k + 1) % 3, (k + 2) % 3
        out: list[Scalar] = [0.0, 0.0, 0.0]
        out[k] = v[k]
        out[i] = sub(mul(c, v[i]), mul(ss, v[j]))
        out[j] = add(mul(ss, v[i]), mul(c, v[j]))
        return out[0], out[1], out[2]
    ss = mul(-1.0, s) if inverse else s
    dot = add(add(mul(axis[0], v[0]), mul(axis[1], v[1])), mul(axis[2], v[2]))
    k2 = mul(sub(1.0, c), dot)
    axv = cross(axis, v)
    return (
        add(add(mul(c, v[0]), mul(ss, axv[0])), mul(k2, axis[0])),
        add(add(mul(c, v[1]), mul(ss, axv[1])), mul(k2, axis[1])),
        add(add(mul(c, v[2]), mul(ss, axv[2])), mul(k2, axis[2])),
    )


def full(v: V3, n: int) -> NDArray[np.float64]:
    """Components as one array of shape (3, n) (constants broadcast)."""
    out = np.empty((3, n))
    for i in range(3):
        out[i] = v[i]
    return out
