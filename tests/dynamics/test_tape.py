"""The recorded recursion (:mod:`ftlog.dynamics.tape`) against the same expressions computed
directly, and the traced RNEA against the untraced one on every bundled robot."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from ftlog.dynamics import vec3 as v3
from ftlog.dynamics.model import build_model
from ftlog.dynamics.rnea import CompiledModel, _tape, _trig, _wrench_components, sensor_wrench
from ftlog.dynamics.tape import Tape
from ftlog.dynamics.urdf import parse_urdf
from ftlog.sim.scenarios import bundled_urdf
from tests.conftest import DATA, random_states, with_base_sensor


def _expressions(x, y, z):  # type: ignore[no-untyped-def]
    """Operations that fold: negations read by sums, products and negations; constants;
    a value read twice; a value no output needs."""
    a = -x
    b = y + a  # y - x
    c = a + z  # z - x
    d = (-y) * 2.5  # y · (-2.5)
    e = a * (-z)  # x · z
    p = -(x * y)
    f = -p
    unused = x * z * 7.0  # noqa: F841 - recorded, and dropped by finish
    g = 3.0 - b * b
    h = (-c) * y + d  # d - c·y
    return [b, c, d, e, f, g, h, 4.0, x]


def test_replay_equals_direct_evaluation() -> None:
    rng = np.random.default_rng(1)
    vals = rng.normal(size=(3, 1000))
    want = [np.broadcast_to(np.asarray(v, float), (1000,)) for v in _expressions(*vals)]
    tape = Tape(3)
    tape.finish(_expressions(*tape.inputs))
    out = np.empty((len(want), 1000))
    tape.run(vals, out)
    for k, w in enumerate(want):
        np.testing.assert_allclose(out[k], w, rtol=1e-15, atol=1e-15, err_msg=str(k))
    # folded: no negation left, the unused product gone, registers reused
    names = [f.__name__ for f, _, _ in tape._program]
    assert "negative" not in names
    assert tape.n_ops == 9  # b c d e, x·y, b·b and 3 - it, c·y and d - it
    assert tape._n_regs < 3 + tape.n_ops
    # a second run of another length, and the first length again: the same results
    short = np.empty((len(want), 7))
    tape.run(vals[:, :7], short)
    np.testing.assert_array_equal(short, out[:, :7])
    again = np.empty_like(out)
    tape.run(vals, again)
    np.testing.assert_array_equal(again, out)


def _models():  # type: ignore[no-untyped-def]
    yield "ur5_ft", build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    yield "paper", build_model(parse_urdf(bundled_urdf("paper_3dof.urdf")), "ft_sensor")
    yield "wrist", build_model(parse_urdf(bundled_urdf("ur5_wrist_probe.urdf")), "ft_wrist")
    panda = with_base_sensor((DATA / "panda.urdf").read_text(), "panda_link0")
    yield "panda", build_model(parse_urdf(panda), "ft_sensor")


@pytest.mark.parametrize("name", ["ur5_ft", "paper", "wrist", "panda"])
def test_traced_rnea_equals_the_untraced_recursion(name: str) -> None:
    model = dict(_models())[name]
    rng = np.random.default_rng(4)
    q, dq, ddq = random_states(model, 301, rng)
    qt, dqt, ddqt = (np.ascontiguousarray(x.T) for x in (q, dq, ddq))
    cm = CompiledModel(model)
    comps = _wrench_components(cm, qt, dqt, ddqt, lambda j: _trig(j, qt))
    direct = np.stack([np.broadcast_to(np.asarray(c, float), (301,)) for c in comps])
    traced = sensor_wrench(model, q, dq, ddq, block=64)
    np.testing.assert_allclose(traced, direct.T, rtol=1e-12, atol=1e-12)
    assert _tape(model) is _tape(model)  # recorded once per model


def test_threads_replay_into_their_own_registers() -> None:
    """Blocks of one session on several threads: each thread binds its own registers."""
    model = dict(_models())["ur5_ft"]
    rng = np.random.default_rng(5)
    q, dq, ddq = random_states(model, 4000, rng)
    one = sensor_wrench(model, q, dq, ddq, block=4000)
    with ThreadPoolExecutor(4) as pool:
        parts = list(
            pool.map(
                lambda s: sensor_wrench(model, q[s:], dq[s:], ddq[s:], block=97), [0, 1, 2, 3] * 4
            )
        )
    for s, p in zip([0, 1, 2, 3] * 4, parts, strict=True):
        np.testing.assert_array_equal(p, one[s:])


def test_constant_output_and_vec3_folding_on_symbols() -> None:
    tape = Tape(1)
    (x,) = tape.inputs
    # a diagonal inertia's zeros fold away on symbols as on arrays
    m = v3.matvec([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], (x, x, x))
    tape.finish(list(m))
    out = np.empty((3, 5))
    tape.run(np.arange(5.0)[None], out)
    np.testing.assert_array_equal(out, [2 * np.arange(5.0), np.arange(5.0), np.zeros(5)])
    assert tape.n_ops == 1


def test_a_thread_keeps_two_lengths_bound() -> None:
    """A long session's blocks differ in length: a thread keeps the programs of two lengths
    (its blocks' and the last one's), not one per length (70 rows each, for the UR5)."""
    model = dict(_models())["ur5_ft"]
    rng = np.random.default_rng(6)
    q, dq, ddq = random_states(model, 3000, rng)
    tape = _tape(model)
    nj = model.n_joints
    rows = np.concatenate([q.T, dq.T, ddq.T, np.cos(q.T), np.sin(q.T)])
    want = sensor_wrench(model, q, dq, ddq)
    for n in (3000, 2999, 1500, 1234, 3000):
        out = np.empty((6, n))
        tape.run(np.ascontiguousarray(rows[:, :n]), out)  # on this thread
        assert len(tape._local.bound) <= 2
        np.testing.assert_array_equal(out.T, want[:n])
    assert rows.shape[0] == 5 * nj
