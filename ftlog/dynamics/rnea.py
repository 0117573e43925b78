"""Vectorized recursive Newton–Euler over all frames of a session at once.

This is the paper's Eqs. 27–33 (outward velocity/acceleration recursion, inward force
recursion) generalized from its DH form to URDF trees, revolute and prismatic joints, and a
sensor anywhere in the tree. Every quantity is held component-major, shape ``(3, N)`` for
``N`` frames, so that each step is a handful of contiguous numpy operations; frames are
processed in blocks that fit the cache. The only Python loops run over joints and blocks,
never over frames.

Conventions: ``w`` angular velocity, ``dw`` angular acceleration, ``a`` linear acceleration
of the frame origin, all expressed in the frame itself; gravity enters as an upward
acceleration of the root (as in Pinocchio). The *predicted sensor reading* is the wrench the
carried robot exerts on the sensor: minus the wrench the sensor must apply to it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.model import RobotModel, Step
from ftlog.dynamics.urdf import Pose

F64 = NDArray[np.float64]
BLOCK = 8192


def _cross(a: F64, b: F64) -> F64:
    """Cross product of component-major vectors, shapes (3, N) (or (3, 1) / (3,) with (3, N))."""
    return np.stack(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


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
    return u * c + s * _cross_const(axis, u) + axis[:, None] * k


class _Motion:
    """Angular velocity, angular acceleration and linear acceleration of a frame, (3, N) each."""

    __slots__ = ("a", "dw", "w")

    def __init__(self, w: F64, dw: F64, a: F64) -> None:
        self.w, self.dw, self.a = w, dw, a


def _const_transform(m: _Motion, pose: Pose) -> _Motion:
    """Motion of a frame rigidly attached at ``pose`` (parent_T_frame) to the frame of ``m``."""
    rt = pose.rotation.T
    p = pose.translation
    a = m.a
    if np.any(p):
        a = a + _cross_const(-p, m.dw) + _cross(m.w, _cross_const(-p, m.w))
    return _Motion(rt @ m.w, rt @ m.dw, rt @ a)


def _step_forward(
    m: _Motion, step: Step, q: F64, dq: F64, ddq: F64, cs: tuple[F64, F64] | None
) -> _Motion:
    """Motion of a step's child frame from its parent's motion and the joint's state (N,)."""
    j = _const_transform(m, step.parent_T_joint)
    ax = step.axis
    axc = ax[:, None]
    if step.kind == "revolute":
        assert cs is not None
        c, s = cs
        # child = joint frame rotated by +q: a vector's child coordinates are R(-q) u
        w = _rot_axis(ax, c, -s, j.w)
        dw = _rot_axis(ax, c, -s, j.dw)
        a = _rot_axis(ax, c, -s, j.a)
        wj = axc * dq
        return _Motion(w + wj, dw + _cross(w, wj) + axc * ddq, a)
    # prismatic: the child frame slides by q·axis, orientation unchanged
    w, dw = j.w, j.dw
    r = axc * q
    v = axc * dq
    a = j.a + _cross(dw, r) + _cross(w, _cross(w, r)) + 2.0 * _cross(w, v) + axc * ddq
    return _Motion(w, dw, a)


def _to_parent(step: Step, f: F64, n: F64, q: F64, cs: tuple[F64, F64] | None) -> tuple[F64, F64]:
    """Express a wrench (force ``f``, moment ``n`` about the child origin) in the parent body
    frame, moment about the parent origin."""
    ax = step.axis
    if step.kind == "revolute":
        assert cs is not None
        c, s = cs
        f = _rot_axis(ax, c, s, f)
        n = _rot_axis(ax, c, s, n)
        p_j = None
    else:
        p_j = ax[:, None] * q  # child origin in the joint frame
        n = n + _cross(p_j, f)
    r0 = step.parent_T_joint.rotation
    p0 = step.parent_T_joint.translation
    f = r0 @ f
    n = r0 @ n
    if np.any(p0):
        n = n + _cross_const(p0, f)
    return f, n


def _root_motion(model: RobotModel, n: int) -> _Motion:
    zero = np.zeros((3, 1))
    return _Motion(zero, zero, np.broadcast_to(-model.gravity_root[:, None], (3, 1)).copy())


def _sensor_motion(model: RobotModel, q: F64, dq: F64, ddq: F64) -> _Motion:
    """Motion of the sensor frame, (3, N) or (3, 1) each; q, dq, ddq are (n_joints, N)."""
    m = _root_motion(model, q.shape[1])
    for st in model.upstream:
        qi = q[st.q_index]
        cs = (np.cos(qi), np.sin(qi)) if st.kind == "revolute" else None
        m = _step_forward(m, st, qi, dq[st.q_index], ddq[st.q_index], cs)
    return _const_transform(m, model.upstream_T_sensor)


def _block_wrench(model: RobotModel, q: F64, dq: F64, ddq: F64) -> F64:
    nb = q.shape[1]
    ms = [_sensor_motion(model, q, dq, ddq)]
    trig: list[tuple[F64, F64] | None] = []
    for st in model.steps:
        qi = q[st.q_index]
        cs = (np.cos(qi), np.sin(qi)) if st.kind == "revolute" else None
        trig.append(cs)
        ms.append(_step_forward(ms[st.parent], st, qi, dq[st.q_index], ddq[st.q_index], cs))
    # body wrenches about each body origin, body frame
    fs: list[F64] = []
    ns: list[F64] = []
    for body, m in zip(model.bodies, ms, strict=True):
        w = np.broadcast_to(m.w, (3, nb))
        dw = np.broadcast_to(m.dw, (3, nb))
        a = np.broadcast_to(m.a, (3, nb))
        c = body.com
        f = body.mass * (a + _cross(dw, c[:, None]) + _cross(w, _cross(w, c[:, None])))
        iw = body.inertia @ w
        n = body.inertia @ dw + _cross(w, iw) + _cross_const(c, f)
        fs.append(f)
        ns.append(n)
    # inward pass: children before parents
    for k in range(len(model.steps) - 1, -1, -1):
        st = model.steps[k]
        f, n = _to_parent(st, fs[k + 1], ns[k + 1], q[st.q_index], trig[k])
        fs[st.parent] = fs[st.parent] + f
        ns[st.parent] = ns[st.parent] + n
    return -np.concatenate((fs[0], ns[0]))


def sensor_wrench(
    model: RobotModel, q: F64, dq: F64, ddq: F64, block: int = BLOCK
) -> F64:
    """Predicted sensor reading for every frame: the wrench the carried robot exerts on the
    sensor when no external force acts.

    Parameters
    ----------
    model : RobotModel
    q, dq, ddq : ndarray, shape (N, n_joints)
        Joint positions (rad or m), velocities and accelerations, columns in
        ``model.joint_names`` order.
    block : int
        Frames per block (cache size).

    Returns
    -------
    ndarray, shape (N, 6)
        ``fx, fy, fz`` (N) and ``mx, my, mz`` (N·m) in the sensor frame, moments about the
        sensor origin.
    """
    q, dq, ddq = (np.ascontiguousarray(np.asarray(x, dtype=np.float64).T) for x in (q, dq, ddq))
    n = q.shape[1]
    out = np.empty((6, n))
    for s in range(0, n, block):
        e = min(n, s + block)
        out[:, s:e] = _block_wrench(model, q[:, s:e], dq[:, s:e], ddq[:, s:e])
    return out.T.copy()


def link_poses(model: RobotModel, q: F64, links: list[str] | None = None) -> dict[str, tuple[F64, F64]]:
    """Pose of links the sensor carries, in the sensor frame, for every frame.

    Parameters
    ----------
    model : RobotModel
    q : ndarray, shape (N, n_joints)
    links : list of str, optional
        Default: every link beyond the sensor.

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
        rj = np.einsum("ijn,jk->ikn", r_par, r0)
        pj = p_par + np.einsum("ijn,j->in", r_par, st.parent_T_joint.translation)
        qi = qt[st.q_index]
        if st.kind == "revolute":
            c, s = np.cos(qi), np.sin(qi)
            cols = [_rot_axis(st.axis, c, s, np.repeat(np.eye(3)[:, [k]], n, axis=1))
                    for k in range(3)]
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
        r = np.einsum("ijn,jk->nik", rs[bi], b_T_l.rotation)
        p = (ps[bi] + np.einsum("ijn,j->in", rs[bi], b_T_l.translation)).T
        out[ln] = (np.ascontiguousarray(r), np.ascontiguousarray(p))
    return out
