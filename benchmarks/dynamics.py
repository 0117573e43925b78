"""Batch base wrench: ftlog against Pinocchio, same frames, same process, same thread count.

Prints µs/frame for ftlog's vectorized RNEA, a Pinocchio per-frame loop (what a user writes:
one ``pin.rnea`` per frame of an (N, 6) array) and Pinocchio's own batch call
(``rneaInParallel`` over a ``ModelPool``), with the ratios. The robot is the bundled UR5 on
a base sensor (Pinocchio: a free-flyer root at the sensor, whose first six torques are the
base wrench). Run: ``python benchmarks/dynamics.py [--frames N] [--threads T]``.

``--threads`` (default 1) sets both ftlog's block threads (``FTLOG_THREADS``) and
Pinocchio's batch call, to compare at the same count.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pinocchio as pin

from ftlog.dynamics.model import G0, build_model
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.dynamics.urdf import parse_urdf
from ftlog.sim.scenarios import bundled_urdf


def best_of(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=200_000)
    ap.add_argument("--loop-frames", type=int, default=50_000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    os.environ["FTLOG_THREADS"] = str(args.threads)  # ftlog's block loops: the same count
    n = args.frames
    text = bundled_urdf("ur5_ft.urdf")
    model = build_model(parse_urdf(text), "ft_sensor")
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (n, 6))
    dq = rng.normal(0, 1, (n, 6))
    ddq = rng.normal(0, 2, (n, 6))

    pm = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    pm.gravity.linear = np.array([0.0, 0.0, -G0])
    iq = [pm.joints[pm.getJointId(j)].idx_q for j in model.joint_names]
    iv = [pm.joints[pm.getJointId(j)].idx_v for j in model.joint_names]

    ours = {}

    def run_ftlog() -> None:
        ours["w"] = sensor_wrench(model, q, dq, ddq)

    t_ftlog = best_of(run_ftlog, args.repeat) / n

    m = args.loop_frames
    data = pm.createData()
    out = np.empty((m, 6))

    # the joints follow the free-flyer contiguously: plain slices (faster than fancy indexing)
    sq = slice(min(iq), max(iq) + 1)
    sv = slice(min(iv), max(iv) + 1)
    assert list(range(sq.start, sq.stop)) == iq and list(range(sv.start, sv.stop)) == iv

    def run_loop() -> None:
        qq = pin.neutral(pm)
        vv = np.zeros(pm.nv)
        aa = np.zeros(pm.nv)
        for k in range(m):
            qq[sq] = q[k]
            vv[sv] = dq[k]
            aa[sv] = ddq[k]
            out[k] = pin.rnea(pm, data, qq, vv, aa)[:6]
        np.negative(out, out=out)

    t_loop = best_of(run_loop, args.repeat) / m

    pool = pin.ModelPool(pm, args.threads)
    Q = np.zeros((pm.nq, n))
    Q[6] = 1.0
    Q[np.array(iq)] = q.T
    V = np.zeros((pm.nv, n))
    V[np.array(iv)] = dq.T
    A = np.zeros((pm.nv, n))
    A[np.array(iv)] = ddq.T
    tau = np.zeros((pm.nv, n))

    def run_batch() -> None:
        pin.rneaInParallel(args.threads, pool, Q, V, A, tau)

    t_batch = best_of(run_batch, args.repeat) / n

    err = np.max(np.abs(ours["w"] + tau[:6].T)) / np.max(np.abs(tau[:6]))
    err_loop = np.max(np.abs(ours["w"][:m] - out)) / np.max(np.abs(out))
    print(
        f"UR5, base sensor, {n} frames (loop: {m}); threads: ftlog {args.threads}, Pinocchio "
        f"batch {args.threads}"
    )
    print(f"ftlog batch RNEA     {t_ftlog * 1e6:8.3f} µs/frame")
    print(
        f"Pinocchio loop       {t_loop * 1e6:8.3f} µs/frame   ftlog is {t_loop / t_ftlog:5.2f}× "
        "faster (target ≥ 5×)"
    )
    print(
        f"Pinocchio batch      {t_batch * 1e6:8.3f} µs/frame   ftlog is "
        f"{t_batch / t_ftlog:5.2f}× faster (target > 1×)"
    )
    print(f"max relative difference: batch {err:.2e}, loop {err_loop:.2e}")


if __name__ == "__main__":
    main()
