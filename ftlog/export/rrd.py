"""``session.rrd`` for the rerun viewer.

Written through rerun's native module (:mod:`ftlog.export.rerun_native`: the same data as
rerun's SDK would write, without its 0.44 s import). Time series are sent by columns (one
chunk per entity, never one call per sample), on the timeline ``time`` in exact int64 ns.
Entities:

- ``robot/<link>``: each link's pose in the sensor frame over time (decimated to
  ``pose_hz``), with its skeleton (segments to its child joints), its collision
  primitives and its meshes (those the analysis read: ``--package-path``) as static
  geometry.
- ``wrench/{measured,predicted,external}``: the six components as six named series of one
  entity (``fx_n`` … ``mz_nm``), SI units (decimated outside the events for long sessions,
  see :func:`write_rrd`).
- ``wrench/external/norm`` with ``wrench/threshold/{on,off}``: the detection signal;
  ``wrench/external/held`` with ``wrench/threshold/{held_on,held_off}``: the same averaged
  over the sustained scale (0.1 s), which finds light pushes that last.
- ``events``: one text log entry per event, at its peak.
- ``contact/<id>``: the contact of that moment, from the event's start to its end (cleared
  then, so that the 3D view shows only the contacts of its time): the force at the peak as
  an arrow (0.002 m per N) ending at the estimated point on the surface, labelled with the
  event, its force, its link and the runner-up's link with its share of the evidence, a
  sphere of radius ``r95_m`` about the point, the runner-up's arrow (another link's best
  point) and the event's lines of action.
- ``robot/<link>/contacts``: the points of the contacts on that link that have ended, as
  small marks that move with the link (``contact/ended`` for a link not posed).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ftlog.contact.geometry import skeleton
from ftlog.contact.surface import Mesh, normals
from ftlog.detect.events import median_period_s
from ftlog.dynamics.rnea import link_poses
from ftlog.engine.result import Analysis, EventResult, RobotSeries, Series
from ftlog.export.atomic import AtomicFile
from ftlog.rows import finite_rows

__all__ = [
    "ARROW_M_PER_N",
    "AXES",
    "CONTACT_RGBA",
    "LINES_RGBA",
    "MARK_RADIUS_M",
    "MARK_RGBA",
    "MAX_VIEW_FACES",
    "MESH_RGBA",
    "POSE_BLOCK",
    "RUNNER_UP_RGBA",
    "SERIES_BLOCK",
    "SKELETON_RGBA",
    "RrdStream",
    "Sink",
    "quat_xyzw",
    "series_of",
    "write_rrd",
]

AXES = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")
ARROW_M_PER_N = 0.002
POSE_BLOCK = 32_768  # link poses computed and sent this many frames at a time
SERIES_BLOCK = 32_768  # rows of a time series sent at a time (:func:`_scalars`)
MAX_VIEW_FACES = 400_000  # a link's mesh larger than this is left out of the viewer
MESH_RGBA = (170, 176, 186, 255)
SKELETON_RGBA = (96, 102, 112, 255)  # grey: no contact's colour
CONTACT_RGBA = (228, 26, 28, 255)  # the contact's force arrow and its r95 sphere
RUNNER_UP_RGBA = (55, 126, 184, 255)
LINES_RGBA = (255, 127, 0, 255)  # the lines of action
MARK_RGBA = (152, 0, 67, 255)  # the contacts that have ended, on their links
MARK_RADIUS_M = 0.008
F64 = NDArray[np.float64]


def quat_xyzw(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4), x y z w (rerun's order), of rotation matrices (N, 3, 3).

    Shepperd's method: the largest of w², x², y², z² picks the formula, so no branch
    divides by a small number."""
    r = np.asarray(r, dtype=np.float64)
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    cand = np.stack((tr, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]), axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(r), 4))
    # w largest
    s = np.sqrt(np.maximum(1.0 + tr, 1e-300)) * 2.0
    q_w = np.stack(
        ((r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
         (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s), axis=1)  # fmt: skip
    # x, y, z largest
    sx = np.sqrt(np.maximum(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2], 1e-300)) * 2.0
    q_x = np.stack(
        (0.25 * sx, (r[:, 0, 1] + r[:, 1, 0]) / sx, (r[:, 0, 2] + r[:, 2, 0]) / sx,
         (r[:, 2, 1] - r[:, 1, 2]) / sx), axis=1)  # fmt: skip
    sy = np.sqrt(np.maximum(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2], 1e-300)) * 2.0
    q_y = np.stack(
        ((r[:, 0, 1] + r[:, 1, 0]) / sy, 0.25 * sy, (r[:, 1, 2] + r[:, 2, 1]) / sy,
         (r[:, 0, 2] - r[:, 2, 0]) / sy), axis=1)  # fmt: skip
    sz = np.sqrt(np.maximum(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1], 1e-300)) * 2.0
    q_z = np.stack(
        ((r[:, 0, 2] + r[:, 2, 0]) / sz, (r[:, 1, 2] + r[:, 2, 1]) / sz, 0.25 * sz,
         (r[:, 1, 0] - r[:, 0, 1]) / sz), axis=1)  # fmt: skip
    for i, qi in enumerate((q_w, q_x, q_y, q_z)):
        sel = k == i
        q[sel] = qi[sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def _series_rows(
    t: NDArray[np.int64], windows_ns: Sequence[tuple[int, int]], max_points: int
) -> np.ndarray:
    """Rows of the time series at stamps ``t`` (N,) to log: all of them for a short session;
    for a long one every k-th row (at most ``max_points``), and every row within 0.5 s of
    an event (``windows_ns``: each event's ``[start, end)``)."""
    n = len(t)
    if n <= max_points:
        return np.arange(n)
    step = int(np.ceil(n / max_points))
    mask = np.zeros(n, bool)
    mask[::step] = True
    for start, end in windows_ns:
        lo, hi = np.searchsorted(t, [start - 500_000_000, end + 500_000_000])
        mask[lo:hi] = True
    return np.flatnonzero(mask)


def series_of(a: Analysis) -> Series:
    """What :class:`RrdStream.series` logs, from a finished analysis."""
    return Series(
        a.timeline.frames,
        a.compensation.predicted,
        a.compensation.external,
        a.detection.magnitude,
        a.detection.thresholds,
        a.detection.held_magnitude,
        [(ev.t_start_ns, ev.t_end_ns) for ev in a.localization.events],
        a.robot.model,
        Path(a.recording.path).stem,
    )


class Sink(Protocol):
    """Where :func:`write_rrd` logs (:class:`~ftlog.export.rerun_native.NativeSink`; the
    tests pass one that logs through rerun's Python SDK, to compare the two)."""

    def series_names(self, entity: str, names: Sequence[str]) -> None: ...
    def scalars(self, entity: str, t_ns: NDArray[np.int64], values: F64) -> None: ...
    def transforms(
        self, entity: str, t_ns: NDArray[np.int64], translation: F64, quat_xyzw: F64
    ) -> None: ...
    def text_log(
        self, entity: str, t_ns: NDArray[np.int64], texts: Sequence[str], level: str
    ) -> None: ...
    def line_strips(
        self,
        entity: str,
        segments: Sequence[F64],
        radius: float,
        t_ns: int | None = None,
        color: Sequence[int] | None = None,
    ) -> None: ...
    def box(self, entity: str, center: F64, half_size: F64, quat_xyzw: F64) -> None: ...
    def ellipsoid(
        self,
        entity: str,
        center: F64,
        half_sizes: F64,
        t_ns: int | None = None,
        color: Sequence[int] | None = None,
    ) -> None: ...
    def cylinder(
        self, entity: str, length: float, radius: float, center: F64, quat_xyzw: F64
    ) -> None: ...
    def mesh(
        self, entity: str, vertices: F64, index: NDArray[np.int64], normals: F64, color: Any
    ) -> None: ...
    def arrow(
        self,
        entity: str,
        t_ns: int,
        origin: F64,
        vector: F64,
        label: str | None,
        color: Sequence[int],
        radius: float,
    ) -> None: ...
    def points(
        self, entity: str, t_ns: int, positions: F64, radius: float, color: Sequence[int]
    ) -> None: ...
    def clear(self, entity: str, archetype: str, t_ns: int) -> None: ...
    def close(self) -> None: ...


def write_rrd(
    a: Analysis,
    path: Path,
    pose_hz: float = 50.0,
    max_points: int = 200_000,
    sink: Callable[[str, Path], Sink] | None = None,
) -> None:
    """Write the rerun recording of ``a`` to ``path`` atomically.

    Time series of sessions longer than ``max_points`` samples are decimated outside the
    events (every sample within 0.5 s of an event is kept); the frame table keeps them all.
    ``sink(recording_id, path)`` makes the stream (default: rerun's native module).
    """
    s = series_of(a)
    stream = RrdStream(s.recording_id, path, sink)
    try:
        stream.robot(s.robot(), pose_hz)
        stream.series(s, max_points)
        stream.finish(a)
    except BaseException:
        stream.abort()
        raise


class RrdStream:
    """One rerun recording written in three parts, to a temporary file renamed at the end:
    :meth:`robot` (its skeletons, primitives and poses: known once the frame table is, so
    that a caller may log them on another thread while the contacts are detected),
    :meth:`series` (the time series: final once the contacts are detected, logged while
    they are localized), then :meth:`finish` (the meshes the analysis read and the
    events); :meth:`abort` leaves nothing."""

    def __init__(
        self, recording_id: str, path: Path, sink: Callable[[str, Path], Sink] | None = None
    ) -> None:
        if sink is None:
            from ftlog.export.rerun_native import NativeSink

            sink = NativeSink
        self.file = AtomicFile(path)
        try:
            self.rec = sink(recording_id, self.file.tmp)
        except BaseException:
            self.file.discard()
            raise
        self.closed = False

    def robot(self, r: RobotSeries, pose_hz: float = 50.0) -> None:
        """Log the robot (all but its meshes): skeletons, primitives, poses at ``pose_hz``."""
        _log_robot(r, self.rec, pose_hz)

    def series(self, s: Series, max_points: int = 200_000) -> None:
        """Log the time series of ``s``."""
        _log_series(s, self.rec, max_points)

    def finish(self, a: Analysis) -> None:
        """Log the meshes and the events of ``a``, close and put the file in place."""
        _log_meshes(a, self.rec)
        _log_events(a, self.rec)
        self.closed = True
        self.rec.close()
        self.file.commit()

    def abort(self) -> None:
        """Close (when not yet) and remove the temporary file."""
        try:
            if not self.closed:
                self.closed = True
                self.rec.close()
        finally:
            self.file.discard()


def _scalars(rec: Sink, entity: str, t_ns: NDArray[np.int64], values: F64) -> None:
    """``rec.scalars`` a block of :data:`SERIES_BLOCK` rows at a time: rerun encodes each call
    as one chunk, whose buffers grew by reallocation (fresh pages) to hold 200 000 rows."""
    for s0 in range(0, len(t_ns), SERIES_BLOCK):
        rec.scalars(entity, t_ns[s0 : s0 + SERIES_BLOCK], values[s0 : s0 + SERIES_BLOCK])


def _log_series(s: Series, rec: Sink, max_points: int) -> None:
    fr = s.frames
    keep = _series_rows(fr.t_ns, s.windows_ns, max_points)
    whole = keep.size == fr.t_ns.size  # every row: no copies
    t_keep = fr.t_ns if whole else fr.t_ns[keep]
    for name, arr in (
        ("measured", fr.wrench),
        ("predicted", s.predicted),
        ("external", s.external),
    ):
        # one entity, six series: one time column and one call instead of six
        rows = arr if whole else arr[keep]
        ok = finite_rows(rows)
        rec.series_names(f"wrench/{name}", AXES)
        if ok.all():
            _scalars(rec, f"wrench/{name}", t_keep, rows)
        else:
            _scalars(rec, f"wrench/{name}", t_keep[ok], rows[ok])
    _scalars(rec, "wrench/external/norm", t_keep, s.magnitude if whole else s.magnitude[keep])
    ends = fr.t_ns[[0, -1]]
    th = s.thresholds
    levels = [("on", th.on_n), ("off", th.off_n)]
    if s.held_magnitude is not None:
        held = s.held_magnitude if whole else s.held_magnitude[keep]
        _scalars(rec, "wrench/external/held", t_keep, held)
        levels += [("held_on", th.sustain_on_n), ("held_off", th.sustain_off_n)]
    for lvl, val in levels:
        rec.scalars(f"wrench/threshold/{lvl}", ends, np.array([val, val]))


def _log_robot(s: RobotSeries, rec: Sink, pose_hz: float) -> None:
    """The links' skeletons, collision primitives and poses over time."""
    fr = s.frames
    urdf = s.model.urdf
    links = list(s.model.link_body())
    for ln in links:
        segs = [np.stack((p0, p1)) for p0, p1 in skeleton(urdf, ln)]
        rec.line_strips(f"robot/{ln}/skeleton", segs, 0.008, None, SKELETON_RGBA)
        for k, g in enumerate(urdf.links[ln].collisions):
            ent = f"robot/{ln}/collision_{k}"
            tr = g.link_T_geom.translation
            quat = quat_xyzw(g.link_T_geom.rotation[None])[0]  # x, y, z, w
            if g.kind == "box":
                rec.box(ent, tr, np.asarray(g.size) / 2, quat)
            elif g.kind == "sphere":
                rec.ellipsoid(ent, tr, np.full(3, g.size[0]))
            elif g.kind == "cylinder":
                rec.cylinder(ent, g.size[1], g.size[0], tr, quat)
    step = max(1, round(1.0 / (pose_hz * median_period_s(fr.t_ns, max_steps=100_000))))
    sel = np.flatnonzero(fr.valid)[::step]
    for s0 in range(0, sel.size, POSE_BLOCK):  # a block of poses at a time: bounded memory
        blk = sel[s0 : s0 + POSE_BLOCK]
        poses = link_poses(s.model, fr.q[blk], links)
        for ln, (r, p) in poses.items():
            rec.transforms(f"robot/{ln}", fr.t_ns[blk], p, quat_xyzw(r))
        del poses


def _log_meshes(a: Analysis, rec: Sink) -> None:
    """The meshes the analysis read (``--package-path``), as static geometry."""
    for ln in a.robot.model.link_body():
        meshes = [] if a.robot.surfaces is None else a.robot.surfaces.shapes(ln)
        for k, m in enumerate(x for x in meshes if isinstance(x, Mesh)):
            if len(m.tri) > MAX_VIEW_FACES:
                continue  # too large for the viewer; the analysis used it all the same
            n = np.repeat(normals(m.tri), 3, axis=0)  # flat shading: a normal per corner
            idx = np.arange(3 * len(m.tri), dtype=np.int64).reshape(-1, 3)
            rec.mesh(f"robot/{ln}/mesh_{k}", m.tri.reshape(-1, 3), idx, n, MESH_RGBA)


def _log_events(a: Analysis, rec: Sink) -> None:
    """The events: log entries, each contact over its event (cleared at its end) and the
    marks of the contacts that have ended on their links."""
    if not a.localization.events:
        return
    texts = []
    for ev in a.localization.events:
        where = (
            f"on {ev.loc.link} at ({', '.join(f'{x:.3f}' for x in ev.loc.p_sensor)}) m"
            if ev.loc.localized
            else f"unlocalized: {ev.loc.reason}"
        )
        texts.append(
            f"event {ev.event_id}: {ev.peak_force_n:.1f} N, "
            f"{(ev.t_end_ns - ev.t_start_ns) * 1e-6:.0f} ms, {where}"
        )
    t_peak = np.array([ev.t_peak_ns for ev in a.localization.events], np.int64)
    rec.text_log("events", t_peak, texts, "WARN")
    for ev in a.localization.events:
        _log_contact(a, ev, rec)
    _log_marks(a.localization.events, set(a.robot.model.link_body()), rec)


def _log_contact(a: Analysis, ev: EventResult, rec: Sink) -> None:
    """``contact/<id>`` over ``[t_start, t_end)`` of the event: shown from its start,
    cleared at its end."""
    t0, t1 = ev.t_start_ns, ev.t_end_ns
    ent = f"contact/{ev.event_id}"
    shown: list[tuple[str, str]] = []  # (entity, archetype) to clear at the end
    loc = ev.loc
    if loc.localized:
        p = loc.p_sensor
        ru = loc.runner_up
        if ru is None or ru.share < 0.01:
            ru = None
        # one label (the runner-up's beside it would overlap: the two points are close)
        label = f"event {ev.event_id}: {ev.peak_force_n:.0f} N on {loc.link}"
        if ru is not None:
            label += f"\nrunner-up (blue): {ru.link} {ru.share:.0%}"
        vector = ev.force * ARROW_M_PER_N
        rec.arrow(f"{ent}/force", t0, p - vector, vector, label, CONTACT_RGBA, 0.005)
        shown.append((f"{ent}/force", "Arrows3D"))
        if np.isfinite(loc.r95_m):  # where the point is, 95 %
            rec.ellipsoid(f"{ent}/r95", p, np.full(3, loc.r95_m), t0, CONTACT_RGBA)
            shown.append((f"{ent}/r95", "Ellipsoids3D"))
        if ru is not None:
            origin = ru.p_sensor - vector
            rec.arrow(f"{ent}/runner_up", t0, origin, vector, None, RUNNER_UP_RGBA, 0.003)
            shown.append((f"{ent}/runner_up", "Arrows3D"))
    lines = _lines_of_action(a, ev)
    if lines:
        rec.line_strips(f"{ent}/lines", lines, 0.001, t0, LINES_RGBA)
        shown.append((f"{ent}/lines", "LineStrips3D"))
    for e, arch in shown:
        rec.clear(e, arch, t1)


def _log_marks(events: Sequence[EventResult], posed: set[str], rec: Sink) -> None:
    """``robot/<link>/contacts``: at each localized event's end, the points (link frame) of
    every contact on its link that has ended by then; on a link the recording does not pose
    (``posed``: those it does), ``contact/ended`` in the sensor frame at the peak."""
    done: dict[str, list[F64]] = {}
    for ev in sorted(events, key=lambda e: e.t_end_ns):
        link = ev.loc.link
        if not ev.loc.localized or link is None:
            continue
        on_link = link in posed
        ent = f"robot/{link}/contacts" if on_link else "contact/ended"
        done.setdefault(ent, []).append(ev.loc.p_link if on_link else ev.loc.p_sensor)
        pts = np.array(done[ent], np.float64)
        rec.points(ent, ev.t_end_ns, pts, MARK_RADIUS_M, MARK_RGBA)


def _lines_of_action(
    a: Analysis, ev: EventResult, n: int = 12, half_m: float = 0.3
) -> list[np.ndarray]:
    """A few lines of action of the event (Eq. 3), sensor frame, ``half_m`` either side of the
    point of each line nearest the sensor origin (or nearest the estimate)."""
    e = ev.event
    f = a.compensation.external[e.start : e.end, :3]
    m = a.compensation.external[e.start : e.end, 3:]
    fn = np.linalg.norm(f, axis=1)
    ok = np.isfinite(fn) & (fn > 0.3 * np.nanmax(fn))
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return []
    idx = idx[np.linspace(0, idx.size - 1, min(n, idx.size)).round().astype(int)]
    center = ev.loc.p_sensor if ev.loc.localized else np.zeros(3)
    fk, nk = f[idx], fn[idx, None]
    d = fk / nk
    p0 = np.cross(fk, m[idx]) / nk**2  # each line's point nearest the origin
    p0 = p0 + d * np.sum((center - p0) * d, axis=1, keepdims=True)
    seg = np.stack((p0 - half_m * d, p0 + half_m * d), axis=1)  # (lines, 2, 3)
    return list(seg)
