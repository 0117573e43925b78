"""Identification of a robot from its own recordings: ``ftlog identify`` and ``--identify``.

For one or more sessions of the same robot: read and align them as an analysis does
does, then alternate detection and identification. The first fit uses every valid frame
(contacts fall to the fit's outlier rejection); each following one drops the frames near the
contacts detected on the residual of the previous model, until the collision-free frames no
longer change. Each fit gives base parameters, bias and drift (:mod:`ftlog.dynamics.parameter_fit`)
and then the physically consistent parameters nearest the nominal that reproduce them
(:mod:`ftlog.dynamics.consistency`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.compensate import BiasEstimate
from ftlog.detect.events import (
    DetectionSettings,
    detect,
    margin_frames,
    median_period_s,
    near_events,
)
from ftlog.detect.residual import residual_stats
from ftlog.dynamics.consistency import is_consistent, nearest_consistent
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.parameter_fit import (
    Fit,
    SessionData,
    Structure,
    base_structure,
    prior_scale,
    solve,
)
from ftlog.dynamics.regressor import N_PARAMS, model_params, with_params
from ftlog.dynamics.rnea import sensor_wrench
from ftlog.errors import AnalysisError
from ftlog.io.recording import Recording
from ftlog.io.session import read_session
from ftlog.options import AnalyzeOptions, Progress
from ftlog.robot import session_model, wrench_chooser
from ftlog.rows import finite_rows
from ftlog.storage import url
from ftlog.timeline.frames import Frames, build_frames

__all__ = [
    "Identification",
    "IdentifySettings",
    "SessionFit",
    "identification_frames",
    "identified_bias",
    "identify_frames",
    "identify_sessions",
    "session_names",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class IdentifySettings:
    """Options of the identification (``ftlog identify --help``)."""

    max_frames: int = 60_000  # frames used over all sessions (evenly strided)
    max_rounds: int = 4  # detection → identification rounds
    prior_mass: float = 0.1  # relative prior std of each body's mass
    prior_com_m: float = 0.01  # prior std of each centre-of-mass coordinate, m
    free_margin_s: float = 0.1
    detection: DetectionSettings = field(default_factory=DetectionSettings)
    # accelerations for identification: a quintic Savitzky–Golay over 0.15 s (the analysis'
    # cubic over 0.06 s underestimates |ddq| by ~0.1 % on a 0.2 Hz motion, which biases the
    # inertial parameters by several of their standard deviations)
    accel_window_s: float = 0.15
    accel_order: int = 5


@dataclass
class SessionFit:
    """What identification found in one session."""

    name: str
    frames: Frames
    bias_mid: F64  # (6,) sensor bias at the session's midpoint (N, N·m)
    drift: F64  # (6,) per second
    n_used: int
    n_events: int
    rms_nominal: tuple[float, float]  # collision-free |F|, |M| RMS: nominal model, linear bias
    rms_identified: tuple[float, float]  # the same with the identified model, bias and drift

    def bias_at(self, t_ns: NDArray[np.int64]) -> F64:
        """Bias (N, 6) at times ``t_ns`` of this session."""
        return _bias_line(self.frames.t_ns, t_ns, self.bias_mid, self.drift)


@dataclass
class Identification:
    """The identified robot and everything the report shows."""

    nominal: RobotModel
    model: RobotModel
    structure: Structure
    fit: Fit
    pi_nominal: F64  # (10 B,)
    pi: F64  # (10 B,) physically consistent
    pi_scale: F64  # (10 B,) prior std
    fitted_bodies: list[int]
    sessions: list[SessionFit]
    rounds: int
    warnings: list[str]
    #: what the fit chose that the user need not act on (parameters the motion leaves
    #: unexcited, kept near nominal)
    notes: list[str] = field(default_factory=list)

    @property
    def beta_consistent(self) -> F64:
        """Base parameters (P,) of the consistent parameters (vs ``fit.beta``)."""
        out: F64 = self.structure.t_map @ self.pi
        return out


def _stride(frames: list[Frames], max_frames: int) -> int:
    total = sum(int(f.valid.sum()) for f in frames)
    return max(1, -(-total // max(max_frames, 1)))


def _session_data(fr: Frames, stride: int) -> tuple[SessionData, NDArray[np.intp]]:
    ok = fr.valid & finite_rows(fr.wrench)
    sel = np.flatnonzero(ok)[::stride]
    t_s = (fr.t_ns[sel] - fr.t_ns[0]) * 1e-9
    dur = float(fr.t_ns[-1] - fr.t_ns[0]) * 1e-9
    return SessionData(t_s, dur, fr.q[sel], fr.dq[sel], fr.ddq[sel], fr.wrench[sel]), sel


def identify_frames(
    model: RobotModel,
    frames: list[Frames],
    names: list[str],
    settings: IdentifySettings | None = None,
    progress: Progress | None = None,
) -> Identification:
    """Identify ``model``'s inertial parameters and each session's bias and drift.

    Parameters
    ----------
    model : RobotModel
        The nominal robot (its kinematics are kept).
    frames : list of Frames
        Aligned sessions (:func:`ftlog.timeline.frames.build_frames` with ``model.joint_names``).
    names : list of str
        A name per session (for the report).
    """
    st = settings or IdentifySettings()
    say = progress or (lambda _m: None)
    warnings: list[str] = []
    structure = base_structure(model)
    if not len(structure.columns):
        raise AnalysisError("no inertial parameter of this robot shows in the sensor's reading")
    pi0 = model_params(model)
    scale = prior_scale(model, st.prior_mass, st.prior_com_m)
    stride = _stride(frames, st.max_frames)
    say(f"identifying {len(structure.columns)} base parameters on every {stride}. frame")
    data, sels = [], []
    for fr in frames:
        d, sel = _session_data(fr, stride)
        if len(sel) < 100:
            raise AnalysisError(f"{len(sel)} valid frames: too few to identify from (need 100)")
        d.prepare(model, structure)
        data.append(d)
        sels.append(sel)
    fitted = sorted({int(c) // N_PARAMS for c in np.flatnonzero(np.abs(structure.t_map).sum(0))})
    cols = np.concatenate([np.arange(N_PARAMS * b, N_PARAMS * (b + 1)) for b in fitted])
    masks = [np.ones(len(s), bool) for s in sels]
    cur = model
    pi = pi0.copy()
    fit: Fit | None = None
    events_n = [0] * len(frames)
    rounds = 0
    for rounds in range(1, st.max_rounds + 1):
        fit = solve(data, masks, structure, pi0, scale)
        info_sqrt = np.asarray(np.linalg.cholesky(fit.info + fit.prior_info).T, np.float64)
        sub = nearest_consistent(
            structure.t_map[:, cols],
            fit.beta - structure.t_map @ _masked(pi0, cols),
            info_sqrt,
            pi0[cols],
            scale[cols],
        )
        pi = pi0.copy()
        pi[cols] = sub
        cur = with_params(model, pi)
        new_masks, frees = [], []
        for k, (fr, sel) in enumerate(zip(frames, sels, strict=True)):
            ext = fr.wrench - sensor_wrench(cur, fr.q, fr.dq, fr.ddq)
            ext -= _bias_line(fr.t_ns, fr.t_ns, fit.bias[k] - structure.bias_map @ pi, fit.drift[k])
            ok = fr.valid & finite_rows(ext)
            events, _, _ = detect(fr.t_ns, ext[:, :3], ok, st.detection)
            events_n[k] = len(events)
            free = ok & ~near_events(
                events, len(ok), margin_frames(median_period_s(fr.t_ns), st.free_margin_s)
            )
            new_masks.append(free[sel])
            frees.append((free, ext))
        say(
            f"round {rounds}: {fit.n_frames} frames, noise {fit.sigma[:3].mean():.3g} N / "
            f"{fit.sigma[3:].mean():.3g} N·m, {sum(events_n)} contacts excluded"
        )
        if all(np.array_equal(a, b) for a, b in zip(masks, new_masks, strict=True)) and rounds > 1:
            break
        masks = new_masks
    assert fit is not None
    for b in fitted:
        if not is_consistent(pi[N_PARAMS * b : N_PARAMS * (b + 1)]):
            warnings.append(
                f"body {model.bodies[b].frame}: the identified parameters are at the edge of "
                "physical consistency"
            )
    if fit.condition > 1e6:
        warnings.append(
            f"the motion excites the parameters poorly (condition number {fit.condition:.3g}): "
            "use longer, faster, more varied motion"
        )
    weak = [n for n, e in zip(structure.names, fit.excited, strict=True) if not e]
    notes: list[str] = []
    if weak:
        notes.append(
            f"{len(weak)} of {len(weak) + int(fit.excited.sum())} base parameters not excited by "
            f"the data (kept near nominal): {', '.join(weak[:5])}{'…' if len(weak) > 5 else ''}"
        )
    sessions = []
    for k, (fr, nm) in enumerate(zip(frames, names, strict=True)):
        free, ext = frees[k]
        nominal = fr.wrench - sensor_wrench(model, fr.q, fr.dq, fr.ddq)
        sessions.append(
            SessionFit(
                nm,
                fr,
                fit.bias[k] - structure.bias_map @ pi,
                fit.drift[k],
                int(masks[k].sum()),
                events_n[k],
                _rms(nominal - _line_fit(fr.t_ns, nominal, free), free),
                _rms(ext, free),
            )
        )
    return Identification(
        model, cur, structure, fit, pi0, pi, scale, fitted, sessions, rounds, warnings, notes
    )


def _line_fit(t_ns: NDArray[np.int64], res: F64, use: NDArray[np.bool_]) -> F64:
    """The least-squares bias and linear drift (N, 6) of a residual ``res`` (N, 6) over the
    frames ``use``: what a tare that tracks drift would leave of a model's error."""
    t = (t_ns - t_ns[0]).astype(np.float64) * 1e-9
    basis = np.stack((np.ones_like(t), t), axis=1)
    coef = np.linalg.lstsq(basis[use], res[use], rcond=None)[0]
    out: F64 = basis @ coef
    return out


def _rms(ext: F64, use: NDArray[np.bool_]) -> tuple[float, float]:
    st = residual_stats(ext, use)
    return st.force_rms_n, st.moment_rms_nm


def _masked(pi: F64, cols: NDArray[np.intp]) -> F64:
    """``pi`` with the entries ``cols`` set to zero (what the fit leaves alone)."""
    out = pi.copy()
    out[cols] = 0.0
    return out


def _bias_line(
    session_t_ns: NDArray[np.int64], t_ns: NDArray[np.int64], bias_mid: F64, drift: F64
) -> F64:
    """Bias (N, 6) at ``t_ns``: ``bias_mid`` (6,) at the midpoint of the session whose frame
    stamps are ``session_t_ns``, changing by ``drift`` (6,) per second."""
    t0 = float(session_t_ns[0])
    mid = 0.5 * (float(session_t_ns[-1]) - t0)
    t = (t_ns.astype(np.float64) - t0 - mid) * 1e-9
    out: F64 = bias_mid[None, :] + t[:, None] * drift[None, :]
    return out


def identified_bias(ident: Identification, t_ns: NDArray[np.int64]) -> BiasEstimate:
    """The first session's identified bias and drift as a tare (mode ``identified``): the
    line through its values at the first and last frame."""
    ends = np.array([t_ns[0], t_ns[-1]], dtype=np.int64)
    vals = ident.sessions[0].bias_at(ends)
    return BiasEstimate(
        [(int(ends[0]), int(ends[0]) + 1), (int(ends[1]) - 1, int(ends[1]))],
        vals,
        "identified",
        ["no rest window: the bias is the identified bias with its linear drift"],
    )


def identification_frames(
    rec: Recording,
    model: RobotModel,
    gap_periods: float,
    settings: IdentifySettings,
    fixed: dict[str, float] | None = None,
    max_frames: int | None = None,
) -> Frames:
    """A session's frames as identification wants them (its own acceleration filter). With
    ``max_frames``, on every k-th wrench sample only, k such that about twice that many
    remain: the joints are filtered as before (windows are in seconds), and the fit takes
    at most ``max_frames`` of them anyway — an hour at 1 kHz then costs no second
    full-rate frame table."""
    wrench = rec.wrench
    if max_frames is not None and len(wrench.t_ns) > 2 * max_frames:
        k = len(wrench.t_ns) // (2 * max_frames)
        wrench = replace(wrench, t_ns=wrench.t_ns[::k], wrench=wrench.wrench[::k])
    return build_frames(
        wrench,
        rec.joints,
        model.joint_names,
        gap_periods,
        settings.accel_window_s,
        [],
        accel_order=settings.accel_order,
        fixed=fixed,
    )


def identify_sessions(
    paths: Sequence[Path | str],
    opts: AnalyzeOptions,
    settings: IdentifySettings | None = None,
    progress: Progress | None = None,
) -> tuple[Identification, list[str]]:
    """``ftlog identify``: read every session, check they are one robot, identify.

    The robot model comes from ``opts.urdf`` or the first session's ``/robot_description``.
    Returns the identification and the reading's warnings.
    """
    st = settings or IdentifySettings()
    say = progress or (lambda _m: None)
    warnings: list[str] = []
    model: RobotModel | None = None
    frames = []
    for path in paths:
        say(f"reading {path}")
        rec = read_session(path, opts.wrench_topic, opts.joints_topic, say, wrench_chooser(opts))
        m, _, rec = session_model(rec, opts)
        warnings.extend(f"{url.name(path)}: {w}" for w in rec.warnings)
        if model is None:
            model = m
        elif m.sensor != model.sensor or m.joint_names != model.joint_names:
            raise AnalysisError(
                f"{path}: another robot or sensor ({m.sensor}, {len(m.joint_names)} joints) "
                f"than the first session's ({model.sensor}, {len(model.joint_names)} joints)"
            )
        frames.append(identification_frames(rec, model, opts.gap_periods, st, opts.fixed_joints))
    if model is None:
        raise AnalysisError("no session to identify from")
    ident = identify_frames(model, frames, session_names(paths), st, say)
    return ident, warnings


def session_names(paths: Sequence[Path | str]) -> list[str]:
    """Session names for the report: file stems, made unique."""
    out: list[str] = []
    for p in paths:
        if isinstance(p, str):  # a URL
            nm = url.stem(p) if p.endswith((".mcap", ".bag")) else url.name(p)
        else:
            nm = p.stem if p.is_file() else p.name
        k, base = 1, nm
        while nm in out:
            k += 1
            nm = f"{base}-{k}"
        out.append(nm)
    return out
