"""The sensor reading as a linear function of the bodies' inertial parameters.

The Newton–Euler equations of a rigid body are linear in its ten inertial parameters

    pi = [m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]

with ``h = m c`` the first moment and ``I`` the inertia about the *body origin* (body axes);
this is Pinocchio's ``Inertia.toDynamicParameters`` order. The body wrench about its origin
is ``f = m a + dw × h + w × (w × h)``, ``n = I dw + w × (I w) + h × a``, and the inward
recursion only moves wrenches between frames, so the predicted reading (the paper's Eqs.
31–33) is ``Y(q, dq, ddq) @ pi`` for all bodies' parameters stacked. :func:`regressor`
builds ``Y`` for every frame at once, reusing the batch outward pass of
:mod:`ftlog.dynamics.rnea`; the columns of a subtree travel inward together, as one array of
shape (columns, frames) per component.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics import vec3 as v3
from ftlog.dynamics.model import Body, RobotModel
from ftlog.dynamics.rnea import (
    BLOCK_MANY,
    BLOCK_ONE,
    CompiledModel,
    Motion,
    body_motions,
    wrench_to_parent,
)
from ftlog.dynamics.vec3 import V3
from ftlog.parallel import block_size, run_blocks

__all__ = [
    "N_PARAMS",
    "PARAM_NAMES",
    "body_params",
    "inertial_params",
    "model_params",
    "params_to_inertial",
    "regressor",
    "with_params",
]

F64 = NDArray[np.float64]

#: Parameters per body, and their names in order.
N_PARAMS = 10
PARAM_NAMES = ("m", "hx", "hy", "hz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

_E = np.eye(3)
# symmetric basis matrices of the inertia entries, in PARAM_NAMES order
_I_BASIS = []
for _i, _j in ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)):
    _b = np.zeros((3, 3))
    _b[_i, _j] = _b[_j, _i] = 1.0
    _I_BASIS.append(v3.clean(_b))


def inertial_params(mass: float, com: F64, inertia: F64) -> F64:
    """The ten parameters (10,) of a mass, centre of mass (3,) and inertia about it (3, 3),
    all in one frame; the inertia is moved to that frame's origin."""
    m, c = float(mass), np.asarray(com, float)
    i_o = inertia + m * (float(c @ c) * _E - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])


def body_params(body: Body) -> F64:
    """A body's ten inertial parameters (10,), inertia moved to the body origin."""
    return inertial_params(body.mass, body.com, body.inertia)


def model_params(model: RobotModel) -> F64:
    """All bodies' parameters stacked, shape (10 B,), body order."""
    return np.concatenate([body_params(b) for b in model.bodies])


def params_to_inertial(pi: F64) -> tuple[float, F64, F64]:
    """(mass, centre of mass (3,), inertia about it (3, 3)) of one body's parameters (10,).

    A body with no positive mass gets a zero centre of mass and zero inertia."""
    m = float(pi[0])
    if m <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    c = np.asarray(pi[1:4], float) / m
    xx, xy, yy, xz, yz, zz = pi[4:10]
    i_o = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], float)
    return m, c, i_o - m * (float(c @ c) * _E - np.outer(c, c))


def with_params(model: RobotModel, pi: F64) -> RobotModel:
    """A copy of ``model`` whose bodies carry the parameters ``pi`` (10 B,)."""
    bodies = []
    for k, b in enumerate(model.bodies):
        m, c, i_c = params_to_inertial(pi[N_PARAMS * k : N_PARAMS * (k + 1)])
        bodies.append(Body(b.frame, m, c, i_c, b.body_T_link))
    return RobotModel(
        model.urdf,
        model.sensor,
        model.joint_names,
        bodies,
        model.steps,
        model.upstream,
        model.upstream_T_sensor,
        model.gravity_root,
        model.external,
    )


def _body_columns(m: Motion) -> list[tuple[V3, V3]]:
    """The ten (force, moment) columns of one body's wrench about its origin, body frame."""
    cols: list[tuple[V3, V3]] = [(m.a, v3.ZERO)]
    for k in range(3):
        e = v3.const(_E[k])
        f = v3.vadd(v3.cross(m.dw, e), v3.cross(m.w, v3.cross(m.w, e)))
        cols.append((f, v3.cross(e, m.a)))
    for basis in _I_BASIS:
        n = v3.vadd(v3.matvec(basis, m.dw), v3.cross(m.w, v3.matvec(basis, m.w)))
        cols.append((v3.ZERO, n))
    return cols


def _stack(cols: list[V3], nb: int) -> V3:
    """Columns as one V3 of (C, nb) arrays."""
    out = []
    for i in range(3):
        a = np.empty((len(cols), nb))
        for r, c in enumerate(cols):
            a[r] = c[i]
        out.append(a)
    return out[0], out[1], out[2]


def _cat(a: V3, b: V3) -> V3:
    """Two stacks of columns, one after the other."""
    x, y, z = (np.concatenate((np.asarray(u), np.asarray(v))) for u, v in zip(a, b, strict=True))
    return x, y, z


def _block_regressor(cm: CompiledModel, q: F64, dq: F64, ddq: F64) -> F64:
    nb = q.shape[1]
    ms, trig = body_motions(cm, q, dq, ddq)
    nbody = len(ms)
    fs: list[V3] = []
    ns: list[V3] = []
    owners: list[list[int]] = []  # which bodies' columns each stack holds, in order
    for k, m in enumerate(ms):
        cols = _body_columns(m)
        fs.append(_stack([c[0] for c in cols], nb))
        ns.append(_stack([c[1] for c in cols], nb))
        owners.append([k])
    for k in range(len(cm.steps) - 1, -1, -1):
        j = cm.steps[k]
        f, n = wrench_to_parent(j, fs[k + 1], ns[k + 1], q[j.q_index], trig[k])
        p = j.parent
        fs[p] = _cat(fs[p], f)
        ns[p] = _cat(ns[p], n)
        owners[p] = owners[p] + owners[k + 1]
    out = np.empty((6, N_PARAMS * nbody, nb))
    f0, n0 = fs[0], ns[0]
    for pos, body in enumerate(owners[0]):
        src = slice(N_PARAMS * pos, N_PARAMS * (pos + 1))
        dst = slice(N_PARAMS * body, N_PARAMS * (body + 1))
        for i in range(3):
            out[i, dst] = -np.asarray(f0[i])[src]
            out[3 + i, dst] = -np.asarray(n0[i])[src]
    return out


def regressor(model: RobotModel, q: F64, dq: F64, ddq: F64, block: int | None = None) -> F64:
    """The regressor of the predicted sensor reading for every frame.

    Parameters
    ----------
    model : RobotModel
        Its kinematics are used; its inertial parameters are not.
    q, dq, ddq : ndarray, shape (N, n_joints)
        Joint positions, velocities and accelerations, columns in ``model.joint_names`` order.
    block : int, optional
        Frames per block.

    Returns
    -------
    ndarray, shape (N, 6, 10 B)
        ``Y`` such that ``Y[k] @ model_params(model)`` equals ``sensor_wrench`` at frame ``k``
        (force then moment, sensor frame, moments about the sensor origin); column
        ``10 b + i`` is parameter ``PARAM_NAMES[i]`` of body ``b``.
    """
    q, dq, ddq = (np.asarray(x, dtype=np.float64) for x in (q, dq, ddq))
    cm = CompiledModel(model)
    n = q.shape[0]
    out = np.empty((n, 6, N_PARAMS * len(model.bodies)))
    block = block or block_size(BLOCK_ONE, BLOCK_MANY) // 4  # 70 columns a frame: smaller

    def one(s: int) -> None:
        e = min(n, s + block)
        qb, dqb, ddqb = (np.ascontiguousarray(x[s:e].T) for x in (q, dq, ddq))
        out[s:e] = _block_regressor(cm, qb, dqb, ddqb).transpose(2, 0, 1)

    run_blocks(one, range(0, n, block))
    return out
