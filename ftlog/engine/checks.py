"""Checks of a session's data and model that become warnings: units, a model that leaves
more than the sensor's noise, the options' choices."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.events import Thresholds, thin
from ftlog.detect.residual import model_excess
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.rnea import accel_sensitivity
from ftlog.dynamics.sensor_link import better_links
from ftlog.errors import AnalysisError
from ftlog.options import METHODS, WRENCH_KINDS, AnalyzeOptions
from ftlog.paper.method import PAIRS
from ftlog.rows import finite_rows, row_norms
from ftlog.timeline.frames import Frames

__all__ = [
    "FAR_EXCESS",
    "FLOOR_MIN",
    "check_options",
    "far_residual",
    "floored_excess",
    "massless_warning",
    "predicted_accel_noise",
    "unit_checks",
]

F64 = NDArray[np.float64]


#: a collision-free residual this many times the sensor's noise, with the model in use,
#: is a warning: the robot's own load is not explained, and weaker contacts are not seen
FAR_EXCESS = 10.0


#: the least noise floor (N, N·m) the excess is measured against: an ideal sensor's residual
#: is all model error, but too small to matter
FLOOR_MIN = (0.005, 0.0005)


def predicted_accel_noise(model: RobotModel, frames: Frames) -> tuple[float, float] | None:
    """RMS |F| and |M| of the wrench error that each joint's predicted acceleration error
    (:class:`~ftlog.timeline.accel.JointFilter`) causes, over up to 200 evenly spread frames."""
    err = np.array(
        [
            frames.accel.joints[j].accel_error if j in frames.accel.joints else 0.0
            for j in model.joint_names
        ]
    )
    idx = thin(np.flatnonzero(frames.valid), 200)
    if not len(idx) or not np.isfinite(err).all():
        return None
    sens = accel_sensitivity(model, frames.q[idx], frames.dq[idx], frames.ddq[idx])
    var = np.einsum("njc,j->nc", sens**2, err**2)  # independent errors per joint
    return float(np.sqrt(var[:, :3].sum(1).mean())), float(np.sqrt(var[:, 3:].sum(1).mean()))


def unit_checks(
    model: RobotModel, frames: Frames, pred: F64, free: NDArray[np.bool_] | None = None
) -> list[str]:
    """Warnings for data whose units look wrong: a wrench in mN (or kN) instead of N, from
    the measured force against the robot's predicted load (and, when that is off, the links
    whose orientation explains the readings better: :mod:`ftlog.dynamics.sensor_link`, on
    the ``free`` frames); joint angles in degrees, from their range."""
    out = []
    ok = frames.valid & finite_rows(pred)
    idx = thin(np.flatnonzero(ok))  # medians (and ranges) need no more rows
    if ok.sum() > 100:
        fm = row_norms(frames.wrench[idx, :3])
        fp = row_norms(pred[idx, :3])
        ratio = float(np.median(fm)) / max(float(np.median(fp)), 1e-9)
        if float(np.median(fp)) > 1.0 and not 0.2 < ratio < 5.0:
            unit = (
                " (as if in mN)"
                if 200 < ratio < 5000
                else (" (as if in kN)" if 2e-4 < ratio < 5e-3 else "")
            )
            rows = idx if free is None else thin(np.flatnonzero(ok & free))
            fits = better_links(
                model.urdf,
                model.sensor,
                model.joint_names,
                frames.q[rows],
                frames.wrench[rows, :3],
                pred[rows, :3],
            )
            elsewhere = (
                f"; or the sensor is not at `{model.sensor}`: its readings are the weight of "
                f"{fits[0].mass_kg:.3g} kg turning with "
                + " or ".join(f"`{f.link}` (the URDF: {f.carried_kg:.3g} kg)" for f in fits[:3])
                + f", within {fits[0].residual_n:.2g} N (--sensor-frame {fits[0].link})"
                if fits
                else ""
            )
            out.append(
                f"the measured force is {ratio:.3g}× the robot's predicted load{unit}: "
                "check the wrench's units and the URDF's masses" + elsewhere
            )
    reach = np.abs(frames.q[idx]).max(axis=0) if len(idx) else None
    for i, jn in enumerate(model.joint_names):
        j = model.urdf.joints[jn]
        if j.type == "prismatic" or reach is None:
            continue
        if float(reach[i]) > 2 * np.pi + 0.5:
            out.append(
                f"joint {jn} reaches {float(reach[i]):.4g} rad, more than a "
                "turn: are the joint states in degrees?"
            )
    return out


def floored_excess(ext: F64, free: NDArray[np.bool_]) -> tuple[float, float, float, float, float]:
    """:func:`~ftlog.detect.residual.model_excess` of ``ext`` (N, 6) over the ``free`` (N,)
    frames with its floors held at ``FLOOR_MIN`` at least: (excess, the larger of force's and
    moment's RMS over their floor; force RMS; force floor; moment RMS; moment floor)."""
    f_rms, f_floor, m_rms, m_floor = model_excess(ext, free)
    f_floor, m_floor = max(f_floor, FLOOR_MIN[0]), max(m_floor, FLOOR_MIN[1])
    return max(f_rms / f_floor, m_rms / m_floor), f_rms, f_floor, m_rms, m_floor


def far_residual(excess: float, f_rms: float, m_rms: float, thr: Thresholds) -> str:
    """The warning for a model that leaves ``excess`` × the sensor's noise unexplained."""
    return (
        f"the model in use leaves a collision-free residual of {f_rms:.3g} N / {m_rms:.3g} N·m "
        f"per axis ({excess:.0f}× the sensor's noise): the robot's own load is not explained, "
        f"and the detection's on-level is {thr.on_n:.3g} N, so weaker contacts could not be "
        "seen (check the URDF against the robot, its tool (--payload) and the sensor frame)"
    )


def check_options(opts: AnalyzeOptions) -> None:
    """Refuse an unknown method or pair choice (one line each)."""
    if opts.method not in METHODS:
        raise AnalysisError(f"unknown method {opts.method!r}; choose from {', '.join(METHODS)}")
    if opts.wrench_kind not in WRENCH_KINDS:
        raise AnalysisError(
            f"unknown wrench kind {opts.wrench_kind!r}; choose from {', '.join(WRENCH_KINDS)}"
        )
    if opts.wrench_kind == "external" and opts.identify:
        raise AnalysisError(
            "--identify needs a measured wrench: an external estimate carries nothing of the "
            "robot's own load to identify"
        )
    if opts.paper_pairs not in PAIRS:
        raise AnalysisError(
            f"unknown paper pairs {opts.paper_pairs!r}; choose from {', '.join(PAIRS)}"
        )


def massless_warning(model: RobotModel) -> str | None:
    """The warning for a model that predicts nothing of the robot's own load: no link has
    a mass, or nothing the sensor carries has one (a tool the URDF does not describe)."""
    if model.external or sum(b.mass for b in model.bodies) > 0:  # (a tool's has)
        return None
    massless = all(lk.inertial is None or lk.inertial.mass <= 0 for lk in model.urdf.links.values())
    if massless:
        return (
            "no link of the URDF has a mass (<inertial>): the description carries no "
            "dynamics (a xacro may need an argument for them, franka_description's "
            "gazebo:=true), so nothing of the robot's own load is predicted"
        )
    return (
        f"the URDF gives no mass to anything the sensor {model.sensor} carries; "
        "give the tool's with --payload MASS,CX,CY,CZ"
    )
