"""The batch base wrench against Pinocchio's RNEA (an independent implementation)."""

from __future__ import annotations

import numpy as np
import pytest

from ftlog.dynamics.model import G0, build_model
from ftlog.dynamics.rnea import link_poses, sensor_wrench
from ftlog.dynamics.urdf import parse_urdf
from tests.conftest import DATA, ROOT, random_states, with_base_sensor

pin = pytest.importorskip("pinocchio")

CASES = {
    "ur5": (DATA / "ur5_robot.urdf", "world"),
    "panda": (DATA / "panda.urdf", "panda_link0"),
    # four continuous joints (Pinocchio's unbounded revolutes: cos θ, sin θ)
    "kinova_gen3": (DATA / "kinova_gen3.urdf", "base_link"),
}


def _pin_model(text: str):  # type: ignore[no-untyped-def]
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    model.gravity.linear = np.array([0.0, 0.0, -G0])
    return model


def _configuration(pmodel, names, q):  # type: ignore[no-untyped-def]
    """Pinocchio's configuration for joint angles ``q`` (J,): an unbounded revolute (a URDF
    continuous joint) takes two numbers there, cos θ and sin θ."""
    qq = pin.neutral(pmodel)
    for n, x in zip(names, q, strict=True):
        j = pmodel.joints[pmodel.getJointId(n)]
        if j.nq == 2:
            qq[j.idx_q : j.idx_q + 2] = np.cos(x), np.sin(x)
        else:
            qq[j.idx_q] = x
    return qq


def _pin_base_wrench(pmodel, names, q, dq, ddq):  # type: ignore[no-untyped-def]
    """Reading of a sensor at the free-flyer root: minus the wrench needed to hold the robot."""
    data = pmodel.createData()
    out = np.empty((len(q), 6))
    vi = [pmodel.joints[pmodel.getJointId(n)].idx_v for n in names]
    for k in range(len(q)):
        qq = _configuration(pmodel, names, q[k])
        vv = np.zeros(pmodel.nv)
        aa = np.zeros(pmodel.nv)
        vv[vi] = dq[k]
        aa[vi] = ddq[k]
        tau = pin.rnea(pmodel, data, qq, vv, aa)
        out[k] = -tau[:6]
    return out


@pytest.mark.parametrize("name", sorted(CASES))
def test_base_wrench_matches_pinocchio(name: str) -> None:
    path, root = CASES[name]
    text = with_base_sensor(path.read_text(), root)
    model = build_model(parse_urdf(text), "ft_sensor")
    rng = np.random.default_rng(7)
    q, dq, ddq = random_states(model, 200, rng)
    ours = sensor_wrench(model, q, dq, ddq, block=37)  # odd block: exercises block edges
    ref = _pin_base_wrench(_pin_model(text), model.joint_names, q, dq, ddq)
    scale = np.linalg.norm(ref, axis=1, keepdims=True)
    assert np.max(np.abs(ours - ref) / scale) < 1e-9


def test_paper_arm_matches_pinocchio() -> None:
    text = (ROOT / "ftlog" / "data" / "paper_3dof.urdf").read_text()
    model = build_model(parse_urdf(text), "ft_sensor")
    rng = np.random.default_rng(3)
    q, dq, ddq = random_states(model, 100, rng)
    ours = sensor_wrench(model, q, dq, ddq)
    ref = _pin_base_wrench(_pin_model(text), model.joint_names, q, dq, ddq)
    scale = np.linalg.norm(ref, axis=1, keepdims=True)
    assert np.max(np.abs(ours - ref) / scale) < 1e-9


def test_static_weight_at_rest() -> None:
    """At rest the reading is the robot's weight, pointing down, whatever the pose."""
    text = with_base_sensor(
        (DATA / "ur5_robot.urdf").read_text(), "world", rpy="0 0 0", xyz="0 0 0"
    )
    urdf = parse_urdf(text)
    model = build_model(urdf, "ft_sensor")
    mass = sum(lk.inertial.mass for lk in urdf.links.values() if lk.inertial)
    q = np.random.default_rng(1).uniform(-3, 3, (10, model.n_joints))
    w = sensor_wrench(model, q, np.zeros_like(q), np.zeros_like(q))
    np.testing.assert_allclose(w[:, :3], np.tile([0, 0, -mass * G0], (10, 1)), atol=1e-9)


@pytest.mark.parametrize("name", sorted(CASES))
def test_link_poses_match_pinocchio(name: str) -> None:
    path, root = CASES[name]
    text = with_base_sensor(path.read_text(), root)
    model = build_model(parse_urdf(text), "ft_sensor")
    pm = _pin_model(text)
    data = pm.createData()
    q, _, _ = random_states(model, 20, np.random.default_rng(5))
    poses = link_poses(model, q)
    for k in range(len(q)):
        qq = _configuration(pm, model.joint_names, q[k])
        pin.framesForwardKinematics(pm, data, qq)
        for ln, (r, p) in poses.items():
            fid = pm.getFrameId(ln)
            np.testing.assert_allclose(r[k], data.oMf[fid].rotation, atol=1e-12)
            np.testing.assert_allclose(p[k], data.oMf[fid].translation, atol=1e-12)


def _as_revolute(text: str, joint: str) -> str:
    """The same robot with fixed joint ``joint`` made revolute (held at zero): Pinocchio then
    reports the wrench transmitted through it, ``data.f``."""
    import re

    pat = re.compile(rf'<joint name="{joint}" type="fixed">(.*?)</joint>', re.S)
    body = pat.search(text).group(1)  # type: ignore[union-attr]
    return pat.sub(
        f'<joint name="{joint}" type="revolute">{body}<axis xyz="0 0 1"/>'
        '<limit lower="-3.14" upper="3.14" effort="1" velocity="1"/></joint>',
        text,
    )


def test_fixed_rotation_products_are_einsums_to_the_bit() -> None:
    """link_poses' products of per-frame rotations by a fixed one: einsum's sums, signed
    zeros included (einsum sums from +0: a row of -0.0 products gives +0.0)."""
    from ftlog.dynamics.rnea import _times_fixed

    rng = np.random.default_rng(1)
    for trial in range(20):
        r, m = rng.normal(size=(3, 3, 500)), rng.normal(size=(3, 3))
        r[rng.random(r.shape) < 0.3] = -0.0
        m[rng.random(m.shape) < 0.3] = -0.0 if trial % 2 else 0.0
        want, got = np.einsum("ijn,jk->ikn", r, m), _times_fixed(r, m)
        assert np.array_equal(got, want) and (np.signbit(got) == np.signbit(want)).all()
    assert not np.signbit(_times_fixed(np.full((3, 3, 1), -0.0), np.eye(3))).any()


def test_wrist_sensor_matches_pinocchio() -> None:
    """The wrench a tool with mass exerts on a wrist sensor of a moving UR5 (issue 8)."""
    text = (ROOT / "ftlog" / "data" / "ur5_wrist_probe.urdf").read_text()
    model = build_model(parse_urdf(text), "ft_wrist")
    assert model.upstream and model.bodies[0].mass == pytest.approx(0.35)
    pm = pin.buildModelFromXML(_as_revolute(text, "probe_mount"))
    pm.gravity.linear = np.array([0.0, 0.0, -G0])
    data = pm.createData()
    jid = pm.getJointId("probe_mount")
    rng = np.random.default_rng(11)
    q, dq, ddq = random_states(model, 100, rng)
    ours = sensor_wrench(model, q, dq, ddq)
    iq = [pm.joints[pm.getJointId(n)].idx_q for n in model.joint_names]
    ref = np.empty_like(ours)
    for k in range(len(q)):
        qq, vv, aa = pin.neutral(pm), np.zeros(pm.nv), np.zeros(pm.nv)
        qq[iq], vv[iq], aa[iq] = q[k], dq[k], ddq[k]
        pin.rnea(pm, data, qq, vv, aa)
        # into the sensor frame: both placements are relative to the parent joint's frame
        sensor_M_joint = (
            pm.frames[pm.getFrameId("ft_wrist")].placement.inverse() * pm.jointPlacements[jid]
        )
        f = sensor_M_joint.act(data.f[jid])
        ref[k] = -np.concatenate((f.linear, f.angular))
    scale = np.linalg.norm(ref, axis=1, keepdims=True)
    assert np.max(np.abs(ours - ref) / scale) < 1e-9
