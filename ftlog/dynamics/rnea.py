"""Vectorized recursive Newton–Euler over all frames of a session at once.

This is the paper's Eqs. 27–33 (outward velocity/acceleration recursion, inward force
recursion) generalized from its DH form to URDF trees, revolute and prismatic joints, and a
sensor anywhere in the tree. Every vector is held as three component arrays of shape
``(N,)`` for ``N`` frames (see :mod:`ftlog.dynamics.vec3`: constants such as a fixed base's
zero velocity or a diagonal inertia's zeros fold away), so that each step is a handful of
contiguous numpy operations; frames are processed in blocks that fit the cache. The only
Python loops run over joints and blocks, never over frames.

Conventions: ``w`` angular velocity, ``dw`` angular acceleration, ``a`` linear acceleration
of the frame origin, all expressed in the frame itself; gravity enters as an upward
acceleration of the root (as in Pinocchio). The *predicted sensor reading* is the wrench the
carried robot exerts on the sensor: minus the wrench the sensor must apply to it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics import vec3 as v3
from ftlog.dynamics.model import RobotModel, Step
from ftlog.dynamics.tape import Tape
from ftlog.dynamics.vec3 import V3
from ftlog.parallel import block_size, run_blocks

__all__ = [
    "BLOCK_MANY",
    "BLOCK_ONE",
    "CompiledJoint",
    "CompiledModel",
    "Motion",
    "Trig",
    "accel_sensitivity",
    "body_motions",
    "link_poses",
    "sensor_wrench",
    "wrench_to_parent",
]

F64 = NDArray[np.float64]
BLOCK_ONE, BLOCK_MANY = 8192, 32768  # frames per block on one thread, on several


def _cross_const(c: F64, b: F64) -> F64:
    """``c × b`` for a constant ``c`` of shape (3,) and ``b`` of shape (3, N)."""
    return np.stack(
        (c[1] * b[2] - c[2] * b[1], c[2] * b[0] - c[0] * b[2], c[0] * b[1] - c[1] * b[0])
    )


def _rot_axis(axis: F64, c: F64, s: F64, u: F64) -> F64:
    """Rotate ``u`` (3, N) about the constant unit ``axis`` by the angle with cos ``c``, sin ``s``
    (each (N,)): Rodrigues' formula ``u c + s (axis × u) + (1 - c)(axis · u) axis``."""
    dot = axis[0] * u[0] + axis[1] * u[1] + axis[2] * u[2]
    k = (1.0 - c) * dot
    out: F64 = u * c + s * _cross_const(axis, u) + axis[:, None] * k
    return out


class Motion:
    """The motion of one frame, expressed in that frame.

    Attributes
    ----------
    w, dw, a : V3
        Angular velocity (rad/s), angular acceleration (rad/s²) and the linear acceleration
        of the frame's origin (m/s², gravity included as the root's upward acceleration):
        each component an (N,) array over the frames or a float (see
        :mod:`ftlog.dynamics.vec3`).
    """

    __slots__ = ("a", "dw", "w")

    def __init__(self, w: V3, dw: V3, a: V3) -> None:
        self.w, self.dw, self.a = w, dw, a


class CompiledJoint:
    """One :class:`~ftlog.dynamics.model.Step`'s constants, cleaned for folding.

    Attributes
    ----------
    r0, r0t : list of list of float
        ``parent_T_joint``'s rotation (3×3) and its transpose.
    t0, axis : V3
        ``parent_T_joint``'s translation (m) and the joint axis (unit, joint frame).
    prismatic : bool
    parent : int
        Index of the parent body (0: the sensor's); of an upstream step, the previous
        upstream step's (-1: the root).
    q_index : int
        Column of the joint in ``q``.
    """

    __slots__ = ("axis", "parent", "prismatic", "q_index", "r0", "r0t", "t0")

    def __init__(self, st: Step) -> None:
        self.r0 = v3.clean(st.parent_T_joint.rotation)
        self.r0t = v3.clean(st.parent_T_joint.rotation.T)
        self.t0 = v3.const(st.parent_T_joint.translation)
        self.axis = v3.const(st.axis)
        self.prismatic = st.kind == "prismatic"
        self.parent = st.parent
        self.q_index = st.q_index


class CompiledModel:
    """A :class:`~ftlog.dynamics.model.RobotModel`'s constants in folded form (built once
    per call, cheap), for the recursions over all frames.

    Attributes
    ----------
    up : list of CompiledJoint
        The moving joints between the URDF root and the sensor, root first (none for a
        base sensor).
    up_end : tuple
        ``upstream_T_sensor`` as (its rotation's transpose 3×3, its translation V3).
    steps : list of CompiledJoint
        The steps the sensor carries, parents before children.
    bodies : list of (float, V3, list of list of float)
        Each body's mass (kg), centre of mass (m) and inertia about it (kg·m², 3×3), body
        frame.
    root : Motion
        The root's motion: at rest, accelerating upward by gravity.
    """

    def __init__(self, model: RobotModel) -> None:
        self.up = [CompiledJoint(st) for st in model.upstream]
        self.up_end = (
            v3.clean(model.upstream_T_sensor.rotation.T),
            v3.const(model.upstream_T_sensor.translation),
        )
        self.steps = [CompiledJoint(st) for st in model.steps]
        self.bodies = [(float(b.mass), v3.const(b.com), v3.clean(b.inertia)) for b in model.bodies]
        self.root = Motion(v3.ZERO, v3.ZERO, v3.const(-model.gravity_root))


def _const_transform(m: Motion, rt: list[list[float]], p: V3) -> Motion:
    """Motion of a frame attached at a constant pose (rotation transpose ``rt``, origin ``p``)
    to the frame of ``m``."""
    a = m.a
    if p != v3.ZERO:
        a = v3.vadd(a, v3.vadd(v3.cross(m.dw, p), v3.cross(m.w, v3.cross(m.w, p))))
    return Motion(v3.matvec(rt, m.w), v3.matvec(rt, m.dw), v3.matvec(rt, a))


def _step_forward(
    m: Motion, j: CompiledJoint, q: F64, dq: F64, ddq: F64, cs: tuple[F64, F64] | None
) -> Motion:
    """Motion of a step's child frame from its parent's motion and the joint state (N,)."""
    jm = _const_transform(m, j.r0t, j.t0)
    ax = j.axis
    if not j.prismatic:
        assert cs is not None
        c, s = cs
        # child = joint frame rotated by +q: a vector's child coordinates are R(-q) u
        w = v3.rotate(ax, c, s, jm.w, inverse=True)
        dw = v3.rotate(ax, c, s, jm.dw, inverse=True)
        a = v3.rotate(ax, c, s, jm.a, inverse=True)
        wj = v3.vscale(dq, ax)
        return Motion(v3.vadd(w, wj), v3.vadd(v3.vadd(dw, v3.cross(w, wj)), v3.vscale(ddq, ax)), a)
    # prismatic: the child frame slides by q·axis, orientation unchanged
    w, dw = jm.w, jm.dw
    r = v3.vscale(q, ax)
    v = v3.vscale(2.0 * dq, ax)
    a = v3.vadd(jm.a, v3.vadd(v3.cross(dw, r), v3.cross(w, v3.cross(w, r))))
    a = v3.vadd(a, v3.vadd(v3.cross(w, v), v3.vscale(ddq, ax)))
    return Motion(w, dw, a)


def wrench_to_parent(
    j: CompiledJoint, f: V3, n: V3, q: F64, cs: tuple[F64, F64] | None
) -> tuple[V3, V3]:
    """A wrench on a step's child body, expressed on its parent body.

    Parameters
    ----------
    j : CompiledJoint
    f, n : V3
        Force (N) and moment about the child origin (N·m), child frame; each component an
        (N,) array over the frames, a float, or a (C, N) stack of columns.
    q : ndarray, shape (N,)
        The joint's position (rad or m).
    cs : tuple of ndarray, shape (N,) each, or None
        ``(cos q, sin q)`` of a revolute joint (None for a prismatic one).

    Returns
    -------
    f, n : V3
        The same wrench in the parent body frame, moment about the parent origin.
    """
    if not j.prismatic:
        assert cs is not None
        c, s = cs
        f = v3.rotate(j.axis, c, s, f)
        n = v3.rotate(j.axis, c, s, n)
    else:
        n = v3.vadd(n, v3.cross(v3.vscale(q, j.axis), f))  # child origin in the joint frame
    f = v3.matvec(j.r0, f)
    n = v3.matvec(j.r0, n)
    if j.t0 != v3.ZERO:
        n = v3.vadd(n, v3.cross(j.t0, f))
    return f, n


Trig = Callable[[CompiledJoint], "tuple[Any, Any] | None"]


def _trig(j: CompiledJoint, q: F64) -> tuple[F64, F64] | None:
    if j.prismatic:
        return None
    qi = q[j.q_index]
    return np.cos(qi), np.sin(qi)


def _sensor_motion(cm: CompiledModel, q: Any, dq: Any, ddq: Any, trig: Trig) -> Motion:
    """Motion of the sensor frame; q, dq, ddq are (n_joints, N)."""
    m = cm.root
    for j in cm.up:
        m = _step_forward(m, j, q[j.q_index], dq[j.q_index], ddq[j.q_index], trig(j))
    return _const_transform(m, *cm.up_end)


def body_motions(
    cm: CompiledModel, q: Any, dq: Any, ddq: Any, trig: Trig | None = None
) -> tuple[list[Motion], list[tuple[F64, F64] | None]]:
    """The outward pass: every body's motion.

    Parameters
    ----------
    cm : CompiledModel
    q, dq, ddq : ndarray, shape (n_joints, N)
        Joint positions, velocities and accelerations, rows in ``model.joint_names`` order
        (component-major: a row per joint).
    trig : callable, optional
        A joint's ``(cos q, sin q)`` (None for a prismatic joint); default: from ``q``.

    Returns
    -------
    motions : list of Motion
        Each body's motion in its own frame, in ``cm.bodies`` order (the sensor's body
        first).
    trig : list of (ndarray, ndarray) or None
        ``(cos q, sin q)`` of each step of ``cm.steps`` (None for a prismatic one).
    """
    tr: Trig = trig or (lambda j: _trig(j, q))
    ms = [_sensor_motion(cm, q, dq, ddq, tr)]
    cs_steps = [tr(j) for j in cm.steps]
    for j, cs in zip(cm.steps, cs_steps, strict=True):
        i = j.q_index
        ms.append(_step_forward(ms[j.parent], j, q[i], dq[i], ddq[i], cs))
    return ms, cs_steps


def _wrench_components(cm: CompiledModel, q: Any, dq: Any, ddq: Any, trig: Trig) -> list[Any]:
    """The recursion on components: the sensor reading's six, each an (N,) array, a float
    or (when traced, see :func:`_tape`) a :class:`~ftlog.dynamics.tape.Sym`."""
    # each body's wrench (about its origin, body frame) right after its motion: traced, a
    # body's motion is then dead once its children have theirs, and few values are live
    fs: list[V3] = []
    ns: list[V3] = []

    def body(m: Motion) -> None:
        mass, c, inertia = cm.bodies[len(fs)]
        acc = v3.vadd(m.a, v3.vadd(v3.cross(m.dw, c), v3.cross(m.w, v3.cross(m.w, c))))
        f = v3.vscale(mass, acc)
        n = v3.vadd(v3.matvec(inertia, m.dw), v3.cross(m.w, v3.matvec(inertia, m.w)))
        fs.append(f)
        ns.append(v3.vadd(n, v3.cross(c, f)))

    ms = [_sensor_motion(cm, q, dq, ddq, trig)]
    body(ms[0])
    trig_steps = [trig(j) for j in cm.steps]
    for j, cs in zip(cm.steps, trig_steps, strict=True):
        i = j.q_index
        ms.append(_step_forward(ms[j.parent], j, q[i], dq[i], ddq[i], cs))
        body(ms[-1])
    # inward pass: children before parents
    for k in range(len(cm.steps) - 1, -1, -1):
        j = cm.steps[k]
        f, n = wrench_to_parent(j, fs[k + 1], ns[k + 1], q[j.q_index], trig_steps[k])
        fs[j.parent] = v3.vadd(fs[j.parent], f)
        ns[j.parent] = v3.vadd(ns[j.parent], n)
    return [v3.mul(-1.0, x) for x in (*fs[0], *ns[0])]


def _tape(model: RobotModel) -> Tape:
    """The recursion for ``model`` recorded once on symbols (inputs: the rows of q, dq, ddq,
    cos q and sin q), cached on the model."""
    cached = _TAPES.get(id(model))
    if cached is not None and cached[0] is model:
        return cached[1]
    cm = CompiledModel(model)
    nj = model.n_joints
    tape = Tape(5 * nj)
    x = tape.inputs
    q, dq, ddq, cos, sin = (x[k * nj : (k + 1) * nj] for k in range(5))

    def trig(j: CompiledJoint) -> tuple[Any, Any] | None:
        return None if j.prismatic else (cos[j.q_index], sin[j.q_index])

    tape.finish(_wrench_components(cm, q, dq, ddq, trig))
    if len(_TAPES) > 16:
        _TAPES.clear()
    _TAPES[id(model)] = (model, tape)
    return tape


_TAPES: dict[int, tuple[RobotModel, Tape]] = {}


def sensor_wrench(model: RobotModel, q: F64, dq: F64, ddq: F64, block: int | None = None) -> F64:
    """Predicted sensor reading for every frame: the wrench the carried robot exerts on the
    sensor when no external force acts.

    Parameters
    ----------
    model : RobotModel
    q, dq, ddq : ndarray, shape (N, n_joints)
        Joint positions (rad or m), velocities and accelerations, columns in
        ``model.joint_names`` order.
    block : int, optional
        Frames per block (default: :func:`ftlog.parallel.block_size` of ``BLOCK_ONE``,
        ``BLOCK_MANY``).

    Returns
    -------
    ndarray, shape (N, 6)
        ``fx, fy, fz`` (N) and ``mx, my, mz`` (N·m) in the sensor frame, moments about the
        sensor origin.
    """
    q, dq, ddq = (np.asarray(x, dtype=np.float64) for x in (q, dq, ddq))
    if model.external:  # an external wrench's estimate: nothing to predict
        known = np.isfinite(np.hstack((q, dq, ddq))).all(axis=1, keepdims=True)
        zero: F64 = np.where(known, 0.0, np.nan) * np.ones((1, 6))
        return zero
    tape = _tape(model)
    n, nj = q.shape[0], model.n_joints
    out = np.empty((n, 6))
    block = block or block_size(BLOCK_ONE, BLOCK_MANY)

    def one(s: int) -> None:
        e = min(n, s + block)
        # block by block, component-major: memory beyond the result stays at a block a thread
        rows = np.empty((5 * nj, e - s))
        for k, x in enumerate((q, dq, ddq)):
            rows[k * nj : (k + 1) * nj] = x[s:e].T
        np.cos(rows[:nj], out=rows[3 * nj : 4 * nj])
        np.sin(rows[:nj], out=rows[4 * nj :])
        res = np.empty((6, e - s))
        tape.run(rows, res)
        out[s:e] = res.T

    run_blocks(one, range(0, n, block))
    return out


def _times_fixed(r: F64, m: F64) -> F64:
    """``r @ m`` for rotations ``r`` (3, 3, N) by one matrix ``m`` (3, 3): (3, 3, N), as
    ``einsum("ijn,jk->ikn")`` sums it (from zero, j in order: the same to the bit, signed
    zeros included) in three broadcast products (einsum took seven times as long)."""
    out: F64 = r[:, 0, None, :] * m[0, :, None] + 0.0
    out += r[:, 1, None, :] * m[1, :, None]
    out += r[:, 2, None, :] * m[2, :, None]
    return out


def link_poses(
    model: RobotModel, q: F64, links: list[str] | None = None
) -> dict[str, tuple[F64, F64]]:
    """Pose of links the sensor carries, in the sensor frame, for every frame.

    Parameters
    ----------
    model : RobotModel
    q : ndarray, shape (N, n_joints)
    links : list of str, optional
        Default: every link beyond the sensor (the sensor link itself, at the identity,
        only when named).

    Returns
    -------
    dict of str to (R, p)
        ``sensor_T_link`` per frame: ``R`` of shape (N, 3, 3) and ``p`` of shape (N, 3),
        so that ``p_sensor = R @ p_link + p``.
    """
    qt = np.asarray(q, dtype=np.float64).T
    n = qt.shape[1]
    rs: list[F64] = [np.broadcast_to(np.eye(3)[:, :, None], (3, 3, n))]
    ps: list[F64] = [np.zeros((3, n))]
    for st in model.steps:
        r_par, p_par = rs[st.parent], ps[st.parent]
        r0 = st.parent_T_joint.rotation
        rj = _times_fixed(r_par, r0)
        pj = p_par + np.einsum("ijn,j->in", r_par, st.parent_T_joint.translation)
        qi = qt[st.q_index]
        if st.kind == "revolute":
            c, s = np.cos(qi), np.sin(qi)
            cols = [
                _rot_axis(st.axis, c, s, np.repeat(np.eye(3)[:, [k]], n, axis=1)) for k in range(3)
            ]
            rq = np.stack(cols, axis=1)  # (3, 3, N): column k = R(q) e_k
            rs.append(np.einsum("ijn,jkn->ikn", rj, rq))
            ps.append(pj)
        else:
            rs.append(rj)
            ps.append(pj + np.einsum("ijn,j->in", rj, st.axis) * qi)
    out: dict[str, tuple[F64, F64]] = {}
    for ln, (bi, b_T_l) in model.link_body().items():
        if links is not None and ln not in links:
            continue
        r = _times_fixed(rs[bi], b_T_l.rotation).transpose(2, 0, 1)
        p = (ps[bi] + np.einsum("ijn,j->in", rs[bi], b_T_l.translation)).T
        out[ln] = (np.ascontiguousarray(r), np.ascontiguousarray(p))
    if links is not None and model.sensor in links and model.sensor not in out:
        # the sensor link itself (where a contact beyond it is put when the URDF carries
        # nothing there): the identity
        out[model.sensor] = (np.repeat(np.eye(3)[None], n, axis=0), np.zeros((n, 3)))
    return out


def accel_sensitivity(model: RobotModel, q: F64, dq: F64, ddq: F64) -> F64:
    """∂(sensor wrench)/∂ddq at each of a few states: shape (n, J, 6) for ``q``, ``dq``,
    ``ddq`` (n, J). The reading is affine in the accelerations, so one unit step per joint
    gives the exact column."""
    base = sensor_wrench(model, q, dq, ddq)
    out = np.empty((len(q), model.n_joints, 6))
    for j in range(model.n_joints):
        step = ddq.copy()
        step[:, j] += 1.0
        out[:, j] = sensor_wrench(model, q, dq, step) - base
    return out
