"""The paper's two experiments on its 3-DOF arm (``ftlog simulate paper-exp1|paper-exp2``).

Experiment 1 (Table 2): the robot at rest at θ = (−π/6, −π/6, −π/4); ten collisions of 40 …
220 N along the table's force vectors at p_c = (204.32, 68.96, 518.46) mm, one every 1.2 s,
each 300 ms long. Experiment 2 (Table 3): ten sessions, one per point of the table; the
robot rests, then accelerates from the experiment-1 pose with θ̈ = (0.3491, 0.1746, 0.4363)
rad/s², and a 100 N collision along the table's vector peaks at t = 3 s of the recording.

In both the force turns by ``turn_deg`` (20°) about an axis perpendicular to the table's
vector during each contact, passing through it at the peak: a fixed direction gives one line
of action, from which no method can find a point. Each point is attached to the link nearest
to it at the collision pose (the paper does not say which link it is on); the choices are
listed in ``fixtures/README.md``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ftlog.contact.localize import assign_link
from ftlog.dynamics.model import RobotModel, build_model
from ftlog.dynamics.urdf import parse_urdf
from ftlog.paper.tables import EXP1_Q, EXP2_DDQ, TABLE2, TABLE3, PaperRow
from ftlog.sim.motion import ContactSpec, RampTrajectory
from ftlog.sim.scenarios import bundled_urdf, random_perpendicular, unit_vector
from ftlog.sim.session import SensorNoise, SessionSpec, simulate

__all__ = [
    "CONTACT_S",
    "EXP1_EVERY_S",
    "EXP1_FIRST_S",
    "EXP2_MOTION_S",
    "EXP2_PEAK_S",
    "JOINTS",
    "exp1_spec",
    "exp2_spec",
    "noise_free",
    "paper_text",
    "simulate_paper",
]

JOINTS = ["joint1", "joint2", "joint3"]
CONTACT_S = 0.3
EXP1_FIRST_S, EXP1_EVERY_S = 1.5, 1.2
EXP2_PEAK_S = 3.0
#: Table 3's points lie on the arm after 0.9 s of the stated motion (RMS 17 mm from the
#: links' axes, all within 35 mm, inside the 40 mm radius) and far from it after 3 s (RMS
#: 211 mm): the motion starts 0.9 s before the collision's peak, after a rest.
EXP2_MOTION_S = 0.9


def noise_free() -> SensorNoise:
    """An ideal sensor and encoders (the paper's ADAMS simulation)."""
    return SensorNoise(0.0, 0.0, (0.0,) * 6, (0.0,) * 6, 52, 0.0, 0.0)


def _contact(
    row: PaperRow,
    q: np.ndarray,
    t_start: float,
    rng: np.random.Generator,
    turn_deg: float,
    model: RobotModel,
    magnitude: float | None = None,
) -> ContactSpec:
    p = np.asarray(row.p_c_mm) / 1e3
    link, p_link, _ = assign_link(model, q, p)
    f = np.asarray(row.f_c, dtype=float)
    d = unit_vector(f)
    axis = random_perpendicular(d, rng)
    peak = float(np.linalg.norm(f)) if magnitude is None else magnitude
    return ContactSpec(link, p_link, t_start, CONTACT_S, peak, d, axis, math.radians(turn_deg))


def paper_text() -> str:
    return bundled_urdf("paper_3dof.urdf")


def _model(text: str) -> RobotModel:
    return build_model(parse_urdf(text), "ft_sensor")


def exp1_spec(
    seed: int = 11, noise: SensorNoise | None = None, turn_deg: float = 20.0
) -> tuple[SessionSpec, list[str]]:
    """Experiment 1 as one session."""
    rng = np.random.default_rng(seed)
    text = paper_text()
    q0 = np.asarray(EXP1_Q)
    dur = EXP1_FIRST_S + EXP1_EVERY_S * len(TABLE2) + 0.5
    traj = RampTrajectory(q0, np.zeros(3), dur + 1.0, dur)  # at rest throughout
    spec = SessionSpec(
        "paper-exp1", text, "ft_sensor", traj, seed=seed, noise=noise or SensorNoise()
    )
    model = _model(text)
    spec.contacts = [
        _contact(row, q0, EXP1_FIRST_S + EXP1_EVERY_S * i, rng, turn_deg, model)
        for i, row in enumerate(TABLE2)
    ]
    return spec, JOINTS


def exp2_spec(
    point: int, seed: int = 20, noise: SensorNoise | None = None, turn_deg: float = 20.0
) -> tuple[SessionSpec, list[str]]:
    """Experiment 2, the session of Table 3's row ``point`` (1–10)."""
    rng = np.random.default_rng(seed + point)
    text = paper_text()
    row = TABLE3[point - 1]
    t0 = EXP2_PEAK_S - EXP2_MOTION_S
    traj = RampTrajectory(np.asarray(EXP1_Q), np.asarray(EXP2_DDQ), t0, EXP2_PEAK_S + 0.5)
    q_peak = traj.state(np.array([EXP2_PEAK_S]))[0][0]
    spec = SessionSpec(
        f"paper-exp2-{point:02d}",
        text,
        "ft_sensor",
        traj,
        seed=seed + point,
        noise=noise or SensorNoise(),
    )
    spec.contacts = [
        _contact(
            row,
            q_peak,
            EXP2_PEAK_S - CONTACT_S / 2,
            rng,
            turn_deg,
            _model(text),
            magnitude=row.force_n,
        )
    ]
    return spec, JOINTS


def simulate_paper(name: str, out: Path, noisy: bool = True, **kw: Any) -> list[Path]:
    """Write ``paper-exp1`` (one file) or ``paper-exp2`` (ten files ``<stem>_pNN.mcap``, or
    one with ``point=N``); returns the paths written."""
    noise = None if noisy else noise_free()
    if name == "paper-exp1":
        spec, joints = exp1_spec(noise=noise, **kw)
        simulate(spec, joints, out)
        return [out]
    points = [kw.pop("point")] if kw.get("point") else list(range(1, len(TABLE3) + 1))
    kw.pop("point", None)
    paths = []
    for k in points:
        path = out if len(points) == 1 else out.with_name(f"{out.stem}_p{k:02d}{out.suffix}")
        spec, joints = exp2_spec(k, noise=noise, **kw)
        simulate(spec, joints, path)
        paths.append(path)
    return paths
