"""Where a contact is: its lines of action met in each candidate body's frame, weighed.

Each frame of a contact gives a line of action (Eq. 3); the contact point is fixed on a
body, so in the right body's frame the lines meet (:mod:`ftlog.contact.lines` fits the
point of every candidate body, for many contacts at once). The link and the point are then
weighed against the robot's surface (:mod:`ftlog.contact.evidence`): every candidate body's
fit (on a moving robot only the true body — and bodies that did not move relative to it —
make the lines meet) is projected onto each of its links' surfaces in the fit's own metric,
a push whose direction never turns giving a line, whose entries into the surface are the
hypotheses. The best
hypothesis is reported with its share of the evidence, the runner-up on another link, and
``r95_m``, the radius that holds 95 % of all hypotheses' probability. A contact with no
surface point consistent with its lines, or whose radius is over ``max_r95_m``, is reported
unlocalized instead of as a wrong point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.evidence import (
    NORMAL_REACH_M,
    EvidenceSettings,
    Hypothesis,
    distance_penalty,
    incidence_penalty,
    radius95,
    room_penalty,
    surface_hypotheses,
    weigh,
)
from ftlog.contact.geometry import distance_to_link
from ftlog.contact.lines import Fit, LineSet, SetFit, fit_line_sets, fit_terms
from ftlog.contact.surface import Surfaces, mesh_distance, mesh_entry
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.rnea import link_poses
from ftlog.dynamics.urdf import Pose, Urdf
from ftlog.parallel import even_parts, pipelined
from ftlog.rows import row_dots, row_norms

__all__ = [
    "PART_CELLS",
    "R95_SIGMAS",
    "SLIDE_D2",
    "SLIDE_FLOOR_M",
    "SLIDE_MIN_M",
    "SLIDE_SPAN_S",
    "SLIDE_WINDOWS",
    "TURN_FRAMES_PER_SAMPLE",
    "TURN_SIGNIFICANT",
    "TURN_Z",
    "Candidate",
    "ContactFrames",
    "Localization",
    "LocalizeSettings",
    "RunnerUp",
    "TrackPoint",
    "assign_link",
    "body_poses",
    "candidate_bodies",
    "localize",
    "localize_many",
    "nothing_beyond",
    "shape_misfit",
    "turning",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class LocalizeSettings:
    """Options of the default (link-frame least-squares) method."""

    min_fraction: float = 0.3  # frames whose |F| is at least this fraction of the peak's
    max_frames: int = 600
    max_r95_m: float = 0.02  # a point less sure than this is reported unlocalized
    prior_m: float = 2.0  # the point is within about this of its body's origin
    #: a push that never turns: r95 holds every entry of its line with this share or more
    entry_share: float = 0.01
    evidence: EvidenceSettings = field(default_factory=EvidenceSettings)


@dataclass
class Candidate:
    """One body's fit."""

    link: str
    body: int
    p_body: F64
    residual_m: float
    cond: float
    sigma_m: float
    distance_m: float


@dataclass(frozen=True)
class RunnerUp:
    """The best hypothesis on another link than the chosen one."""

    link: str
    p_link: F64  # (3,), its link's frame, m
    p_sensor: F64  # (3,), sensor frame at the peak, m
    share: float  # its link's share of the evidence


@dataclass
class Localization:
    """The localization of one event.

    Attributes
    ----------
    link : str or None
        The link the contact is on (None when unlocalized).
    p_link : ndarray, shape (3,)
        Contact point in ``link``'s frame, m (NaN when unlocalized).
    p_sensor : ndarray, shape (3,)
        Contact point in the sensor frame at the peak frame, m (NaN when unlocalized).
    residual_m : float
        RMS distance of the lines of action from the point.
    cond : float
        Smallest over largest singular value of the line-direction matrix (≈ the angular
        spread of the lines, rad); near 0 for near-parallel lines.
    sigma_m : float
        Largest standard deviation of the chosen point (its covariance's largest axis).
    r95_m : float
        Radius about ``p_sensor`` that holds 95 % of the probability of all hypotheses (NaN
        when not computed: the paper's method).
    share : float
        The chosen link's share of the evidence (NaN when not computed).
    runner_up : RunnerUp or None
        The best hypothesis on another link.
    on_surface : bool
        Whether the point lies on the link's surface (its shapes or meshes).
    note : str
        For a point localized: what was done to it (the lines met outside every shape of
        its link by more than their tolerance, and the point was moved onto the surface).
    track : list of TrackPoint
        A contact found to slide (then unlocalized): its point in each window of its time
        that localized it.
    """

    link: str | None
    p_link: F64
    p_sensor: F64
    residual_m: float
    cond: float
    sigma_m: float
    n_frames: int
    localized: bool
    reason: str = ""
    candidates: list[Candidate] = field(default_factory=list)
    r95_m: float = float("nan")
    share: float = float("nan")
    runner_up: RunnerUp | None = None
    on_surface: bool = False
    hypotheses: list[Hypothesis] = field(default_factory=list)
    #: what was done to a point localized (moved onto its link's surface), else ""
    note: str = ""
    #: a contact that slides: its point in each window of its time that localized it
    track: list[TrackPoint] = field(default_factory=list)
    #: the link whose shapes the lines met outside of, by more than their tolerance
    outside_link: str | None = None
    #: a push whose force never turned: its lines give one line of action, whose entries
    #: into the surface the wrench cannot tell apart (their shares are the prior's)
    line_only: bool = False


@dataclass(frozen=True)
class TrackPoint:
    """A sliding contact's point fitted on one window of its time.

    Attributes
    ----------
    window : int
        The window's place in time (0 first).
    t_ns : int
        The window's peak frame's stamp.
    link : str
    p_link : ndarray, shape (3,)
        Link frame, m.
    p_sensor : ndarray, shape (3,)
        Sensor frame at the window's peak, m.
    r95_m : float
    """

    window: int
    t_ns: int
    link: str
    p_link: F64
    p_sensor: F64
    r95_m: float


def _substantial(urdf: Urdf, link: str) -> bool:
    """Whether the link has substance: a collision primitive, a mass, or a child away from
    its origin (once per description and link)."""
    return urdf.memo(("substantial", link), lambda: _has_substance(urdf, link))


def _has_substance(urdf: Urdf, link: str) -> bool:
    lk = urdf.links[link]
    if any(g.kind != "mesh" for g in lk.collisions):
        return True
    if lk.inertial is not None and lk.inertial.mass > 0:
        return True
    return any(
        np.linalg.norm(urdf.joints[j].parent_T_joint.translation) > 1e-6
        for j in urdf.child_joints.get(link, [])
    )


def _pose(model: RobotModel, body: int, link: str) -> Pose:
    """``body_T_link``; the identity for the sensor link itself on body 0 (the side a
    contact is put on when the URDF carries nothing beyond the sensor)."""
    pose = model.bodies[body].body_T_link.get(link)
    return pose if pose is not None else Pose()


def _pose_links(model: RobotModel) -> list[str]:
    """The links of body 0 that have substance (a contact can be on them)."""
    return [ln for ln in model.bodies[0].body_T_link if _substantial(model.urdf, ln)]


def nothing_beyond(model: RobotModel) -> str | None:
    """A note when the URDF carries nothing a contact could be on beyond the sensor (its
    frame on the last link, no tool described); None otherwise."""
    if len(model.bodies) > 1 or _pose_links(model):
        return None
    return (
        f"the URDF has nothing beyond the sensor link `{model.sensor}` (no link with a mass "
        "or shape): contacts are reported on its side, at the point their lines of action "
        "meet in its frame; describe the tool in the URDF to have them placed on its surface"
    )


#: the radius of a 3-D normal's 95 % ball in its standard deviations (chi, 3 dof)
R95_SIGMAS = 2.7955


def _beyond_the_sensor(
    model: RobotModel, fit: Fit, frames: int, settings: LocalizeSettings, cands: list[Candidate]
) -> Localization:
    """A contact where the URDF has nothing (the sensor on its last link, no tool): on the
    sensor link's side, at the point its lines of action meet in the sensor frame (on no
    surface); localized when that point is sure to ``max_r95_m``."""
    p = np.asarray(fit.p[0], dtype=float)
    sigma = float(fit.sigma_m[0])
    r95 = R95_SIGMAS * sigma
    sure = bool(np.isfinite(p).all() and np.isfinite(r95) and r95 <= settings.max_r95_m)
    return Localization(
        model.sensor,
        p.copy(),
        p.copy(),
        float(fit.residual_m[0]),
        float(fit.cond[0]),
        sigma,
        frames,
        sure,
        "beyond the sensor, where the URDF has no body: the point the lines of action meet"
        + ("" if sure else f", uncertain (r95 {r95 * 1e3:.0f} mm)"),
        cands,
        r95_m=r95,
        share=1.0,
    )


def _nearest_link(model: RobotModel, body: int, p_body: F64) -> tuple[str, float]:
    links = model.bodies[body].body_T_link
    best = (next(iter(links), model.sensor), float("inf"))
    for ln, pose in links.items():
        if not _substantial(model.urdf, ln):
            continue
        p_l = pose.rotation.T @ (p_body - pose.translation)
        d = distance_to_link(model.urdf, ln, p_l)[0]
        if d < best[1]:
            best = (ln, d)
    return best


def candidate_bodies(model: RobotModel) -> list[int]:
    """Bodies a contact can be on: every moving one, and the links fixed below the sensor when
    they have substance (a base sensor's robot base can be hit too)."""
    first = 0 if any(_substantial(model.urdf, ln) for ln in model.bodies[0].body_T_link) else 1
    # nothing beyond the sensor (its frame on the last link, no tool in the URDF): a contact
    # there is on the sensor link's side, whatever the URDF lacks
    return list(range(first, len(model.bodies))) or [0]


def body_poses(model: RobotModel, q: F64, bodies: list[int]) -> dict[int, tuple[F64, F64]]:
    """``sensor_T_body`` per frame for ``bodies``: (R (K, 3, 3), p (K, 3)) each; body 0 is
    the sensor frame itself."""
    frames = [model.bodies[b].frame for b in bodies if b > 0]
    poses = link_poses(model, q, frames)
    k = len(q)
    out = {}
    for b in bodies:
        if b == 0:
            out[b] = (np.broadcast_to(np.eye(3), (k, 3, 3)), np.zeros((k, 3)))
        else:
            out[b] = poses[model.bodies[b].frame]
    return out


def assign_link(model: RobotModel, q: F64, p_sensor: F64) -> tuple[str, F64, float]:
    """The link nearest to a sensor-frame point at one pose ``q`` (J,): (link, point in the
    link frame, distance to the link's geometry)."""
    bodies = candidate_bodies(model)
    poses = body_poses(model, q[None], bodies)
    best: tuple[str, F64, float] = ("", np.full(3, np.nan), float("inf"))
    for b in bodies:
        r, t = poses[b]
        p_body = r[0].T @ (p_sensor - t[0])
        link, dist = _nearest_link(model, b, p_body)
        if dist < best[2]:
            pose = _pose(model, b, link)
            best = (link, pose.rotation.T @ (p_body - pose.translation), dist)
    return best


TURN_Z = 1.5  # a turn counts when its spread is this many times what noise alone gives
#: ... or when its excess over the noise is this many of its standard errors, taken over a
#: quarter of the frames (neighbouring frames' noise may be correlated: a sensor's filter)
TURN_SIGNIFICANT, TURN_FRAMES_PER_SAMPLE = 3.0, 4.0


def turning(r: F64, force: F64, sigma_f: float) -> tuple[NDArray[np.bool_], F64]:
    """Whether the force's direction, in each body's frame (``r`` (B, K, 3, 3) their
    rotations), turns by more than its noise: the RMS angle of the unit directions from
    their mean against the angle that the force noise ``sigma_f`` (per axis) alone would
    give, either :data:`TURN_Z` times it or significantly more over the K frames (the mean
    square angle over the noise's beyond :data:`TURN_SIGNIFICANT` standard errors,
    ``√(1/K)`` each, on K / :data:`TURN_FRAMES_PER_SAMPLE` frames). A push that never turns
    has lines of action that meet nowhere: their least-squares point is noise, however
    small its formal σ. A light push turns by less than its noise a frame, and its hundreds
    of frames show it (a 2 N push at 100 Hz turning 26°: 1.38 times the noise's angle over
    276 frames). Forces that cancel have no direction to turn from: they turn.

    Returns
    -------
    turns : ndarray of bool, shape (B,)
    directions : ndarray, shape (B, 3)
        The unit mean of the force in each body's frame; NaN for forces that cancel.
    """
    # Rᵀf summed from zero, j in order (as einsum("bkji,kj->bki") sums stacked rotations, to
    # the bit; for a pose broadcast over the frames it summed otherwise, an ulp apart), and
    # the rows' squared lengths as add.reduce sums them, in broadcast products (einsum and
    # the reductions over an axis of three took 2–4× as long)
    f_body = (0.0 + r[..., 0, :] * force[:, 0, None]) + r[..., 1, :] * force[:, 1, None]
    f_body += r[..., 2, :] * force[:, 2, None]
    u = f_body / row_norms(f_body)[..., None]  # (B, K, 3)
    mean = u.sum(axis=1)
    norm = row_norms(mean)
    pushes = norm > 0
    mean = mean / np.where(pushes, norm, 1.0)[:, None]
    c = np.cross(u, mean[:, None])
    spread = np.sqrt(np.mean(row_dots(c, c), axis=1))
    fn = row_norms(force)
    noise = float(np.sqrt(np.mean(2.0 * sigma_f**2 / fn**2)))
    samples = len(force) / TURN_FRAMES_PER_SAMPLE
    with np.errstate(divide="ignore", invalid="ignore"):
        excess = (spread / noise) ** 2 - 1.0 if noise > 0 else np.zeros_like(spread)
    significant = (samples >= 1) & (excess > TURN_SIGNIFICANT / math.sqrt(samples))
    turns: NDArray[np.bool_] = ~pushes | (spread > TURN_Z * noise) | significant
    return turns, np.where(pushes[:, None], mean, np.nan)


def _turns(r: F64, force: F64, sigma_f: float) -> bool:
    """:func:`turning` of one body (``r`` (K, 3, 3))."""
    return bool(turning(r[None], force, sigma_f)[0][0])


def _hypotheses(
    model: RobotModel,
    bodies: list[int],
    fit: Fit,
    common: F64,
    turns: NDArray[np.bool_],
    directions: F64,
    surfaces: Surfaces,
    settings: LocalizeSettings,
) -> list[Hypothesis]:
    """Every (link, surface point) hypothesis of every candidate body, scored."""
    es = settings.evidence
    finite = np.isfinite(fit.chi2)
    if not finite.any():
        return []
    terms = fit_terms(fit, common)
    out: list[Hypothesis] = []
    for i, b in enumerate(bodies):
        if not finite[i]:
            continue
        fit_term = float(terms[i])
        cov = fit.cov[i]
        pushes = bool(np.isfinite(directions[i]).all())  # (forces that cancel have none)
        if not turns[i] and pushes:  # lines that never turn: the point is anywhere on them
            cov = cov + settings.prior_m**2 * np.outer(directions[i], directions[i])
        for ln, pose in model.bodies[b].body_T_link.items():
            if not _substantial(model.urdf, ln):
                continue
            rot = pose.rotation
            p_l = rot.T @ (fit.p[i] - pose.translation)
            c_l = rot.T @ cov @ rot
            d_l = rot.T @ directions[i]
            tri = surfaces.surface(ln)
            # off the modelled surface: near the link's skeleton (no shapes), within the
            # tolerance of its primitives (stand-ins), near its meshes (a hull around it)
            mesh_d = surfaces.distance(ln, p_l)
            if tri is None:
                off, d = 0.0, distance_to_link(model.urdf, ln, p_l)[0] / es.skeleton_sigma_m
            elif mesh_d is None:
                d = distance_to_link(model.urdf, ln, p_l)[0] / es.primitive_sigma_m
                off = es.off_primitive_penalty
            else:
                off, d = es.off_mesh_penalty, mesh_d / es.skeleton_sigma_m
            out.append(Hypothesis(ln, b, p_l, c_l, fit_term + off + d * d, d * d, math.nan, False))
            if tri is None or not pushes:
                continue
            sg = es.primitive_sigma_m if mesh_d is None else es.surface_sigma_m
            reach = 0.0 if mesh_d is None else NORMAL_REACH_M
            for p_s, c_s, d2, cos_in, n in surface_hypotheses(tri, p_l, c_l, d_l, es, sg, reach):
                score = fit_term + distance_penalty(d2, es) + incidence_penalty(cos_in, es)
                out.append(Hypothesis(ln, b, p_s, c_s, score, d2, cos_in, True, 0.0, n))
    weigh(out)
    return out


def _room(
    model: RobotModel,
    h: Hypothesis,
    at_peak: dict[int, tuple[F64, F64]],
    surfaces: Surfaces,
    reach_m: float,
) -> float:
    """How far the outward normal from a surface hypothesis' point runs before it meets
    the robot again (any link's shapes, posed at the peak), up to ``reach_m``; 0 when the
    first face it meets is one it leaves through: the point lies inside another shape (a
    mesh of overlapping shells, or a neighbouring link), where no obstacle can touch it."""
    assert h.normal_link is not None
    r, t = at_peak[h.body]
    pose = _pose(model, h.body, h.link)
    m = r @ pose.rotation
    o_s = m @ h.p_link + r @ pose.translation + t
    n_s = m @ h.normal_link
    o_s = o_s + 1e-3 * n_s  # off the surface it starts on
    best = reach_m
    for b, (rb, tb) in at_peak.items():
        for ln, lp in model.bodies[b].body_T_link.items():
            surf = surfaces.surface(ln)
            if surf is None:
                continue
            ml = rb @ lp.rotation
            tl = rb @ lp.translation + tb
            d_l = ml.T @ n_s
            hit = mesh_entry(surf, ml.T @ (o_s - tl), d_l, exits=True, reach=best)
            if hit is not None and hit[0] < best:
                best = hit[0] if float(hit[1] @ d_l) < 0 else 0.0  # entering, or leaving
    return best + 1e-3 if best > 0 else 0.0


def _in_sensor(model: RobotModel, h: Hypothesis, r: F64, t: F64) -> tuple[F64, F64]:
    """A hypothesis' point and covariance in the sensor frame at the pose ``(r, t)``
    (``sensor_T_body``, shapes (3, 3) and (3,))."""
    pose = _pose(model, h.body, h.link)
    m = r @ pose.rotation
    return m @ h.p_link + r @ pose.translation + t, m @ h.cov_link @ m.T


@dataclass(frozen=True)
class ContactFrames:
    """One contact's frames, for :func:`localize_many` (arguments as :func:`localize`'s)."""

    q: F64
    force: F64
    moment: F64
    peak: int
    offset: tuple[float, float] | None = None
    #: the frames' stamps (K,), ns: a contact that lasts is also fitted in windows of time,
    #: to see whether its point slides (None: it is not)
    t_ns: NDArray[np.int64] | None = None


#: a contact whose loaded frames span this long (s) is also fitted in SLIDE_WINDOWS windows
#: of time; where two of them put the point on its link farther apart than SLIDE_MIN_M and
#: than their r95 together (the two 95 % balls apart), or on other links, it slides, and no
#: one point stands for it
SLIDE_SPAN_S = 0.4
SLIDE_WINDOWS = 3
SLIDE_MIN_M = 0.01


@dataclass(frozen=True)
class _Prepared:
    """A contact's frames chosen and its candidate bodies posed: the lines the fit takes
    (``lines.rot`` (B, K, 3, 3) are also the bodies' turns), and each body's pose at the
    peak (``sensor_T_body``)."""

    lines: LineSet
    at_peak: dict[int, tuple[F64, F64]]


def localize(
    model: RobotModel,
    q: F64,
    force: F64,
    moment: F64,
    peak: int,
    settings: LocalizeSettings,
    sigma_f: float = 0.2,
    sigma_m: float = 0.01,
    surfaces: Surfaces | None = None,
    offset: tuple[float, float] | None = None,
) -> Localization:
    """Localize one contact from its frames.

    Parameters
    ----------
    q : ndarray, shape (K, J)
        Joint positions of the event's frames.
    force, moment : ndarray, shape (K, 3)
        External wrench of those frames, sensor frame.
    peak : int
        Index (into the K frames) of the peak.
    sigma_f, sigma_m : float
        Noise per axis of the external force (N) and moment (N·m), from collision-free time.
    surfaces : Surfaces, optional
        The links' shapes, meshes included when their files are found (default: the URDF's
        primitives only).
    offset : (float, float), optional
        σ per axis of the wrench offset the contact's frames share (N, N·m), from
        :func:`ftlog.detect.residual.offset_sigma`.
    """
    return localize_many(
        model,
        [ContactFrames(q, force, moment, peak, offset)],
        settings,
        sigma_f,
        sigma_m,
        surfaces,
    )[0]


def localize_many(
    model: RobotModel,
    contacts: Sequence[ContactFrames],
    settings: LocalizeSettings,
    sigma_f: float = 0.2,
    sigma_m: float = 0.01,
    surfaces: Surfaces | None = None,
) -> list[Localization]:
    """:func:`localize` of every contact, their bodies posed in one call and their lines
    fitted together (:func:`ftlog.contact.lines.fit_line_sets`: a few large array operations
    for a session's contacts instead of thousands of small ones); each result is what
    :func:`localize` gives the contact alone. A contact with stamps that lasts
    :data:`SLIDE_SPAN_S` is also fitted in windows of time (:func:`_unless_sliding`)."""
    windows = [_windows(c, settings) for c in contacts]
    flat = [*contacts, *(w for ws in windows for w in ws)]
    locs = _localize_all(model, flat, settings, sigma_f, sigma_m, surfaces)
    out, k = locs[: len(contacts)], len(contacts)
    for i, ws in enumerate(windows):
        if ws:
            peaks = [int(w.t_ns[w.peak]) if w.t_ns is not None else -1 for w in ws]
            out[i] = _unless_sliding(out[i], locs[k : k + len(ws)], peaks)
            k += len(ws)
    return out


def _windows(c: ContactFrames, settings: LocalizeSettings) -> list[ContactFrames]:
    """The contact's loaded frames in :data:`SLIDE_WINDOWS` consecutive windows of time,
    when they span :data:`SLIDE_SPAN_S` or more (none otherwise)."""
    use = _frames_used(c, settings)
    if c.t_ns is None or isinstance(use, Localization):
        return []
    if (int(c.t_ns[use[-1]]) - int(c.t_ns[use[0]])) * 1e-9 < SLIDE_SPAN_S:
        return []
    out = []
    for part in np.array_split(use, SLIDE_WINDOWS):
        peak = int(np.argmax(row_norms(c.force[part])))
        out.append(
            ContactFrames(c.q[part], c.force[part], c.moment[part], peak, c.offset, c.t_ns[part])
        )
    return out


def _unless_sliding(
    whole: Localization, windows: list[Localization], peaks_ns: list[int]
) -> Localization:
    """``whole`` unlocalized when the windows of its time put its point on other links, or
    on its link at places farther apart than :data:`SLIDE_MIN_M` and than their r95
    together, or when one window's own fit lies beyond :data:`SLIDE_D2` of the whole's
    (:func:`_window_apart`): a contact that slides (the lines of a point that moves while
    the force turns can meet near one virtual point far from the contact, with a small
    residual); its track is then the windows' points (their peaks stamped ``peaks_ns``)."""
    if not whole.localized:
        return whole
    found = [w for w in windows if w.localized]
    others = sorted({w.link for w in found if w.link is not None and w.link != whole.link})
    same = [w for w in found if w.link == whole.link]
    far, gap = None, 0.0
    for i, a in enumerate(same):
        for b in same[i + 1 :]:
            d = float(np.linalg.norm(a.p_link - b.p_link))
            if d > max(SLIDE_MIN_M, a.r95_m + b.r95_m) and d > gap:
                far, gap = (a, b), d
    fitted = f"slides: fitted in {len(windows)} windows of its time, "
    apart = _window_apart(whole, windows)
    if others:
        why = f"{fitted}its point moves from {whole.link} to {', '.join(others)}"
    elif far is not None:
        why = (
            f"{fitted}its point moves {gap * 1e3:.0f} mm on {whole.link} (r95 "
            f"{far[0].r95_m * 1e3:.0f} and {far[1].r95_m * 1e3:.0f} mm)"
        )
    elif apart is not None:
        k, d2, moved = apart
        why = (
            f"{fitted}its lines in window {k + 1} meet {moved * 1e3:.0f} mm from the whole's "
            f"point on {whole.link}, {math.sqrt(d2):.1f}σ of that window's fit"
        )
    else:
        return whole
    nan3 = np.full(3, np.nan)
    track = [
        TrackPoint(k, peaks_ns[k], w.link, w.p_link, w.p_sensor, w.r95_m)
        for k, w in enumerate(windows)
        if w.localized and w.link is not None
    ]
    return replace(
        whole,
        link=None,
        p_link=nan3,
        p_sensor=nan3,
        localized=False,
        reason=f"{why}: no one point stands for it (its track: tracks.parquet)",
        track=track,
    )


#: a window whose own fit on the contact's link lies farther than this (squared, in its
#: covariance with SLIDE_FLOOR_M added per axis) from the whole contact's fit disagrees
#: with it: the point moved. The whole's frames include the window's, so under a fixed
#: point their difference varies less than the window's fit alone: the test is
#: conservative. (Simulated, 3 × 30 s: windows of fixed points held for seconds, light
#: pushes, hands and probe pushes, at most 11.7; of the 17 slides still localized without
#: it, each had a window at 24 or more.)
SLIDE_D2 = 20.0
SLIDE_FLOOR_M = 0.001


def _window_apart(
    whole: Localization, windows: list[Localization]
) -> tuple[int, float, float] | None:
    """The window whose lines of action, fitted alone, put the point on ``whole``'s link
    farthest from the whole contact's fit in that window's own metric, when farther than
    :data:`SLIDE_D2`: (window, squared distance, distance in m); None otherwise. The fits
    compared are each one's off-surface hypothesis on that link (the lines' own point)."""

    def fitted(loc: Localization) -> Hypothesis | None:
        return next((h for h in loc.hypotheses if h.link == whole.link and not h.on_surface), None)

    h0 = fitted(whole)
    if h0 is None:
        return None
    best: tuple[int, float, float] | None = None
    for k, w in enumerate(windows):
        hw = fitted(w)
        if hw is None or not np.isfinite(hw.cov_link).all():
            continue
        dlt = hw.p_link - h0.p_link
        cov = hw.cov_link + SLIDE_FLOOR_M**2 * np.eye(3)
        d2 = float(dlt @ np.linalg.solve(cov, dlt))
        if d2 > SLIDE_D2 and (best is None or d2 > best[1]):
            best = (k, d2, float(np.linalg.norm(dlt)))
    return best


def _localize_all(
    model: RobotModel,
    contacts: Sequence[ContactFrames],
    settings: LocalizeSettings,
    sigma_f: float,
    sigma_m: float,
    surfaces: Surfaces | None,
) -> list[Localization]:
    """:func:`localize_many` of every contact as it is (no windows)."""
    bodies = candidate_bodies(model)
    uses = [_frames_used(c, settings) for c in contacts]
    # the bodies' poses at every contact's frames used (and its peak) in one call
    rows = {
        i: np.concatenate((u, [c.peak]))
        for i, (c, u) in enumerate(zip(contacts, uses, strict=True))
        if not isinstance(u, Localization)
    }
    posed: dict[int, dict[int, tuple[F64, F64]]] = {}
    if rows:
        q = np.concatenate([contacts[i].q[r] for i, r in rows.items()])
        allp = body_poses(model, q, bodies)
        ends = np.cumsum([0] + [r.size for r in rows.values()])
        for j, i in enumerate(rows):
            sl = slice(int(ends[j]), int(ends[j + 1]))
            posed[i] = {b: (r[sl], t[sl]) for b, (r, t) in allp.items()}
    ready = [
        u if isinstance(u, Localization) else _prepare(bodies, c, u, posed[i])
        for i, (c, u) in enumerate(zip(contacts, uses, strict=True))
    ]
    surf = surfaces or Surfaces(model.urdf)
    prepared = {i: r for i, r in enumerate(ready) if isinstance(r, _Prepared)}
    todo = list(prepared)
    # the fits (large array operations) of each part on a thread while the part before is
    # decided (many small ones, which hold the interpreter)
    cells = [len(bodies) * prepared[i].lines.frames for i in todo]
    parts = [[todo[j] for j in p] for p in even_parts(cells, -(-sum(cells) // PART_CELLS))]

    def fit(part: list[int]) -> list[SetFit]:
        lines = [prepared[i].lines for i in part]
        return fit_line_sets(lines, sigma_f, sigma_m, settings.prior_m)

    def decide(part: list[int], fits: list[SetFit]) -> list[Localization]:
        return [
            _decide(model, bodies, prepared[i], f, surf, settings, sigma_f)
            for i, f in zip(part, fits, strict=True)
        ]

    done = {i: r for i, r in enumerate(ready) if isinstance(r, Localization)}
    for part, locs in zip(parts, pipelined(fit, decide, parts), strict=True):
        done.update(zip(part, locs, strict=True))
    return [done[i] for i in range(len(ready))]


#: the contacts' lines are fitted in parts of about this many candidate frames (bodies ×
#: frames), each part's beside the decisions on the part before (:func:`localize_many`)
PART_CELLS = 1 << 14


def _frames_used(c: ContactFrames, settings: LocalizeSettings) -> NDArray[np.intp] | Localization:
    """The contact's frames of at least ``min_fraction`` of the peak's force (at most
    ``max_frames``, evenly spread); a :class:`Localization` that says why not, with fewer
    than two."""
    fn = row_norms(c.force)
    use = np.flatnonzero(fn >= settings.min_fraction * fn[c.peak])
    if use.size > settings.max_frames:
        use = use[np.linspace(0, use.size - 1, settings.max_frames).round().astype(int)]
    if use.size < 2:
        nan3 = np.full(3, np.nan)
        return Localization(
            None,
            nan3,
            nan3,
            float("nan"),
            0.0,
            float("inf"),
            int(use.size),
            False,
            "fewer than two loaded frames",
        )
    return use


def _prepare(
    bodies: list[int],
    c: ContactFrames,
    use: NDArray[np.intp],
    poses: dict[int, tuple[F64, F64]],
) -> _Prepared:
    """The lines of the frames ``use`` and the bodies posed at them and at the peak
    (``poses``: ``sensor_T_body`` at ``use`` then the peak)."""
    rs = np.stack([np.broadcast_to(poses[b][0][:-1], (use.size, 3, 3)) for b in bodies])
    ts = np.stack([poses[b][1][:-1] for b in bodies])
    return _Prepared(
        LineSet(c.force[use], c.moment[use], rs, ts, c.offset),
        {b: (poses[b][0][-1], poses[b][1][-1]) for b in bodies},
    )


def _decide(
    model: RobotModel,
    bodies: list[int],
    prep: _Prepared,
    fitted: SetFit,
    surf: Surfaces,
    settings: LocalizeSettings,
    sigma_f: float,
) -> Localization:
    """The link and point from the bodies' fits: each fit's hypotheses on its links'
    surfaces weighed (:func:`_hypotheses`, with the room before each), the best chosen, and
    the reason it is left unlocalized when it is."""
    fit: Fit = fitted.fit
    common = fitted.common
    lines = prep.lines
    nan3 = np.full(3, np.nan)
    cands: list[Candidate] = []
    for i, b in enumerate(bodies):  # each body's own fit, for the report (no meshes needed)
        link, dist = _nearest_link(model, b, fit.p[i])
        pose = _pose(model, b, link)
        p_l = pose.rotation.T @ (fit.p[i] - pose.translation)
        cands.append(
            Candidate(
                link,
                b,
                p_l,
                float(fit.residual_m[i]),
                float(fit.cond[i]),
                float(fit.sigma_m[i]),
                dist,
            )
        )
    turns, directions = turning(lines.rot, lines.force, sigma_f)
    hyps = _hypotheses(
        model,
        bodies,
        fit,
        common,
        turns,
        directions,
        surf,
        settings,
    )
    if not hyps and bodies == [0] and not _pose_links(model):
        return _beyond_the_sensor(model, fit, lines.frames, settings, cands)
    if not hyps:
        return Localization(
            None,
            nan3,
            nan3,
            float(np.nanmin(fit.residual_m)),
            float(np.nanmax(fit.cond)),
            float("inf"),
            lines.frames,
            False,
            "no link surface the force pushes into",
            cands,
        )
    at_peak = prep.at_peak
    es = settings.evidence
    for h in hyps:  # room for an obstacle in front of the likelier surface points
        if h.on_surface and h.share > 1e-4:
            h.score += room_penalty(_room(model, h, at_peak, surf, es.obstacle_m), es)
    weigh(hyps)
    k_best = min(range(len(hyps)), key=lambda j: hyps[j].score)
    chosen = hyps[k_best]
    ci = bodies.index(chosen.body)
    in_s = [_in_sensor(model, h, *at_peak[h.body]) for h in hyps]
    p_sensor = in_s[k_best][0]
    r95 = radius95(
        np.array([x[0] for x in in_s]),
        np.array([x[1] for x in in_s]),
        np.array([h.share for h in hyps]),
        p_sensor,
    )
    link_share: dict[str, float] = {}
    for h in hyps:
        link_share[h.link] = link_share.get(h.link, 0.0) + h.share
    line_only = bool(not turns[ci] and np.isfinite(directions[ci]).all())
    entries = [j for j, h in enumerate(hyps) if h.on_surface and h.share >= settings.entry_share]
    if line_only:
        # a push that never turns gives its line of action, not the point along it: every
        # entry of the line into the surface fits the wrench alike, their shares are the
        # prior's, and r95 holds each that the prior leaves a share of entry_share or more
        for j in entries:
            r95 = max(r95, float(np.linalg.norm(in_s[j][0] - p_sensor)))
    others = [j for j, h in enumerate(hyps) if h.link != chosen.link]
    runner = None
    if others:
        o = min(others, key=lambda j: hyps[j].score)
        runner = RunnerUp(hyps[o].link, hyps[o].p_link, in_s[o][0], link_share[hyps[o].link])
    sigma = float(np.sqrt(max(float(np.linalg.eigvalsh(chosen.cov_link).max()), 0.0)))
    # never a point in free air: one outside every shape of its link by more than their
    # tolerance (an off-surface fit, or a surface point updated along a face's plane past
    # the face's end) goes where the line of action through it enters the shapes, its r95
    # grown by the move (it covers where the lines met); nowhere when the line enters none
    p_link, on_surface, outside, moved = chosen.p_link, chosen.on_surface, "", ""
    pose = _pose(model, chosen.body, chosen.link)
    beyond = _beyond_shapes(surf, chosen.link, chosen.p_link, es)
    if beyond is not None:
        gap, tol = beyond
        outside = f"the lines meet {gap * 1e3:.0f} mm outside {chosen.link}'s shapes "
        outside += f"(tolerance {tol * 1e3:g} mm)"
        onto = _line_entry(surf, chosen.link, chosen.p_link, pose.rotation.T @ directions[ci])
        if onto is None:
            return Localization(
                None,
                nan3,
                nan3,
                float(fit.residual_m[ci]),
                float(fit.cond[ci]),
                sigma,
                lines.frames,
                False,
                f"off the body: {outside}, and their line of action enters no surface of it",
                cands,
                r95,
                link_share[chosen.link],
                runner,
                False,
                hyps,
                outside_link=chosen.link,
            )
        shift = onto - chosen.p_link
        r_s, _ = at_peak[chosen.body]
        p_link, on_surface = onto, True
        p_sensor = p_sensor + r_s @ pose.rotation @ shift
        r95 += float(np.linalg.norm(shift))
        moved = f"moved {np.linalg.norm(shift) * 1e3:.0f} mm onto its surface"
    reason = ""
    if chosen.on_surface and chosen.d2 > es.consistent_d2:
        reason = (
            f"no surface point consistent with the lines of action (the nearest, on "
            f"{chosen.link}, is {math.sqrt(chosen.d2):.1f}σ off)"
        )
    elif r95 > settings.max_r95_m:
        what = (
            "the force's direction never turns beyond its noise"
            if not turns[ci]
            else f"lines of action near-parallel (cond {float(fit.cond[ci]):.3g})"
        )
        apart = sorted({hyps[j].link for j in entries})
        if line_only and len(apart) > 1:
            what += (
                f": its line enters {', '.join(apart)}, which the wrench cannot tell apart "
                "(shares by the prior: equal per entry, less beyond the friction cone or "
                "without room for an obstacle)"
            )
        alt = (
            f"; {chosen.link} {link_share[chosen.link]:.0%} against {runner.link} "
            f"{runner.share:.0%}"
            if runner is not None and runner.share > 0.01
            else ""
        )
        if outside:
            what = f"{outside}; {moved}"
        reason = f"uncertain: r95 {r95 * 1e3:.0f} mm ({what}{alt})"
    ok = not reason
    return Localization(
        chosen.link if ok else None,
        p_link if ok else nan3,
        p_sensor if ok else nan3,
        float(fit.residual_m[ci]),
        float(fit.cond[ci]),
        sigma,
        lines.frames,
        ok,
        reason,
        cands,
        r95,
        link_share[chosen.link],
        runner,
        on_surface,
        hyps,
        f"{outside}: {moved}" if ok and outside else "",
        outside_link=chosen.link if outside else None,
        line_only=line_only,
    )


def _beyond_shapes(
    surf: Surfaces, link: str, p_link: F64, es: EvidenceSettings
) -> tuple[float, float] | None:
    """How far ``p_link`` (3,), link frame, lies outside every shape of ``link``, and the
    shapes' tolerance (``surface_sigma_m`` for a link with meshes, ``primitive_sigma_m``
    for one of boxes, cylinders and spheres), when farther than that; None for a point on
    or within its shapes, or on a link without any (its skeleton stands for it)."""
    mesh = surf.surface(link)
    if mesh is None:
        return None
    tol = es.surface_sigma_m if surf.meshed(link) else es.primitive_sigma_m
    gap = mesh_distance(mesh, p_link)
    if gap <= tol:
        return None
    # inside when a ray from the point first crosses a face outwards
    hit = mesh_entry(mesh, p_link, np.array([0.0, 0.0, 1.0]), exits=True)
    if hit is not None and float(hit[1][2]) > 0:
        return None
    return gap, tol


def _line_entry(surf: Surfaces, link: str, p_link: F64, d_link: F64) -> F64 | None:
    """Where the line through ``p_link`` along the force's unit direction ``d_link`` (3,),
    link frame, enters ``link``'s shapes nearest the point (an obstacle pushing along it
    meets the body there): the first entry ahead of the point, or the last one behind it
    (the first face behind it, when the line enters through that face), whichever is
    nearer; None when it enters none."""
    mesh = surf.surface(link)
    if mesh is None or not np.isfinite(d_link).all():
        return None
    d = d_link / np.linalg.norm(d_link)
    ahead = mesh_entry(mesh, p_link, d)
    behind = mesh_entry(mesh, p_link, -d, exits=True)
    steps = [] if ahead is None else [ahead[0]]
    if behind is not None and float(behind[1] @ d) < 0:  # a face the line enters through
        steps.append(-behind[0])
    if not steps:
        return None
    return p_link + min(steps, key=abs) * d


def shape_misfit(
    model: RobotModel, locs: list[Localization], surfaces: Surfaces | None, least: int = 3
) -> float | None:
    """How far this session's contacts lie from the shapes they are put on: the median,
    over the localized contacts whose lines alone pin the point (its body's fit within
    ``3 mm``, σ), of the fit's distance from the chosen link's meshes or primitives (m);
    None with fewer than ``least`` such contacts."""
    d = []
    for loc in locs:
        # (a contact left unlocalized for lying outside its link's shapes counts: it is
        # what shows them off)
        link = loc.link if loc.localized else loc.outside_link
        if link is None or surfaces is None:
            continue
        if surfaces.surface(link) is None:  # a skeleton is no surface to miss
            continue
        body = model.link_body()[link][0]
        fits = [c for c in loc.candidates if c.body == body and c.sigma_m < 0.003]
        if not fits:
            continue
        c = fits[0]
        pc = _pose(model, c.body, c.link)
        pl = _pose(model, c.body, link)
        p_body = pc.rotation @ c.p_body + pc.translation
        p = pl.rotation.T @ (p_body - pl.translation)
        mesh_d = surfaces.distance(link, p)
        d.append(mesh_d if mesh_d is not None else distance_to_link(model.urdf, link, p)[0])
    return float(np.median(d)) if len(d) >= least else None
