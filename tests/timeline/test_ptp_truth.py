"""Point-to-point moves against the simulator's own truth (issue 36): the frames' joint
accelerations and velocities where the acceleration steps at every phase change, at 1 kHz
wrench with 500 Hz joints carrying velocities and at 100 Hz with 79 Hz joints without."""

from __future__ import annotations

import numpy as np
import pytest

from ftlog.io.recording import JointStream, WrenchStream
from ftlog.sim.motion import PtpTrajectory, ptp_moves
from ftlog.timeline.frames import Frames, build_frames

NAMES = [f"j{i}" for i in range(6)]
Q0 = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3])
NOISE = 5e-6  # rad, white, on every joint position


def _frames(w_hz: float, j_hz: float, velocities: bool, seed: int) -> tuple[Frames, PtpTrajectory]:
    rng = np.random.default_rng(seed)
    traj = ptp_moves(Q0, np.full(6, 0.8), 40.0, rng)
    tj = np.round(np.arange(0.0, traj.duration_s, 1.0 / j_hz) * 1e9).astype(np.int64)
    q, dq, _ = traj.state(tj * 1e-9)
    q = q + rng.normal(0.0, NOISE, q.shape)
    vel = dq if velocities else np.full_like(q, np.nan)
    tw = np.round(np.arange(0.0, traj.duration_s, 1.0 / w_hz) * 1e9).astype(np.int64)
    joints = JointStream("/joint_states", tj, NAMES, q, vel)
    wrench = WrenchStream("/wrench", "s", tw, np.zeros((len(tw), 6)))
    return build_frames(wrench, joints, NAMES), traj


def _steps(traj: PtpTrajectory) -> np.ndarray:
    s, m, r = traj.starts_s, traj.moves_s, traj.ramps
    return np.sort(np.concatenate((s, s + r * m, s + (1 - r) * m, s + m)))


@pytest.mark.parametrize(
    ("w_hz", "j_hz", "velocities", "acc_rms", "acc_max", "vel_rms"),
    [(1000.0, 500.0, True, 1e-3, 0.1, 1e-4), (100.0, 79.0, False, 1e-3, 0.02, 1e-4)],
)
def test_accelerations_between_the_steps_are_the_simulators(
    w_hz: float, j_hz: float, velocities: bool, acc_rms: float, acc_max: float, vel_rms: float
) -> None:
    """Between the steps each piece of a move is one quadratic and is fitted whole; the
    frames by a step take its side: more than 50 µs from every step, the frames'
    accelerations are the simulator's within ``acc_rms`` RMS and ``acc_max`` at most (now
    0.07–0.27 mrad/s² RMS at 1 kHz, 0.17–0.24 at 100 Hz; they were 3–9 and 3.6–6.5, their
    largest 0.14–1.07 and 0.06–0.08 rad/s²), and so the velocities at 100 Hz,
    differentiated (0.02 mrad/s RMS; were 0.3–0.6, interpolated across a step's kink). The
    frames within 50 µs of a step may take either side: its instant is known to a few µs."""
    for seed in (1, 2):
        fr, traj = _frames(w_hz, j_hz, velocities, seed)
        t = fr.t_ns * 1e-9
        _, dq, ddq = traj.state(t)
        steps = _steps(traj)
        k = np.clip(np.searchsorted(steps, t), 1, len(steps) - 1)
        gap = np.minimum(np.abs(t - steps[k - 1]), np.abs(t - steps[k]))
        far = fr.valid & (gap > 50e-6) & (t > 0.5) & (t < traj.duration_s - 0.5)
        err_a = (fr.ddq - ddq)[far]
        err_v = (fr.dq - dq)[far]
        assert np.sqrt(np.mean(err_a**2)) < acc_rms, (seed, np.sqrt(np.mean(err_a**2)))
        assert np.abs(err_a).max() < acc_max, (seed, np.abs(err_a).max())
        assert np.sqrt(np.mean(err_v**2)) < vel_rms, (seed, np.sqrt(np.mean(err_v**2)))
