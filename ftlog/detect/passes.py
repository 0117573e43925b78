"""The compensation's passes over a session's frames, written once for a session held whole
and for one in blocks on disk (a :class:`~ftlog.timeline.store.FrameStore`): the tare of
``measured − predicted``, the detection on what is left, the tare again on collision-free
frames only when a contact touches what it used, and the noise again away from the contacts
found; then the collision-free residual's statistics.

The store holds the columns ``t_ns`` (N,), ``wrench`` and ``pred`` (N, 6, sensor frame) and
``rest`` (N,: every joint at rest); the detection puts its smoothed magnitudes in it
(``mag``, ``mag_l``). Two masks a byte a frame are held in memory beside it (``valid``,
``ok``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.compensate import (
    KNOT_S,
    BiasEstimate,
    estimate_bias,
    split_windows,
    windows_of_runs,
)
from ftlog.detect.events import (
    DetectionSettings,
    Event,
    Thresholds,
    detect_in,
    margin_frames,
    near_events,
    robust_sigma,
    runs_in,
    spread_rows,
)
from ftlog.detect.residual import ResidualStats
from ftlog.errors import AnalysisError
from ftlog.timeline.store import FrameStore, StoreColumn, column

__all__ = [
    "HELD_FREE_SHARE",
    "HELD_LIFT",
    "HELD_QUIET",
    "QUIETER",
    "Compensation",
    "PassSettings",
    "Residual",
    "compensate",
    "first_tare",
    "held_contacts",
    "quieter",
    "residual_noise",
    "retare",
    "same_tare",
]

F64 = NDArray[np.float64]

#: the noise measured away from the contacts found sets the levels when it is this much less
QUIETER = 0.9
#: a first pass whose noise is this many times the rest windows' is lifted by something the
#: rest windows do not hold: a contact covering most of the session, or the model's error
#: in motion (:func:`held_contacts` tells them apart)
HELD_LIFT = 3.0
#: ... a contact when, away from the contacts the rest windows' levels find, the motion is
#: as quiet as the rest (its noise at most this many times the rest windows') ...
HELD_QUIET = 2.0
#: ... and those frames are at least this share of the frames in motion (not a residual
#: above the rest's levels nearly everywhere: the model's error)
HELD_FREE_SHARE = 0.15


@dataclass(frozen=True)
class PassSettings:
    """What the passes take of the analysis' options: the tare window (s from the session's
    start; None: from the rest windows), the tare's mode (``--bias``), the detection, and
    the margin (s) around an event within which frames are not collision-free."""

    bias_window_s: tuple[float, float] | None = None
    bias_mode: str = "interpolated"
    detection: DetectionSettings = field(default_factory=DetectionSettings)
    free_margin_s: float = 0.25
    #: whether a session the rest windows show held for most of its length is tared and
    #: detected on them (:func:`held_contacts`); off while a tool the model gives no mass is
    #: still to be weighed (its unexplained weight in motion is not a hand)
    held: bool = True


@dataclass
class Residual:
    """A session's frames in a store, as the passes read them: ``measured − predicted``
    and, less a tare, the external wrench, rows ``[a, b)`` at a time.

    Attributes
    ----------
    store : the frame columns (``t_ns``, ``wrench``, ``pred``, ``rest``)
    valid : (N,) bool, frames with a joint state
    ok : (N,) bool, valid and measured − predicted finite
    origin_ns : the time origin of the tare's interpolation (the session's first frame)
    period_s : the frames' median period, s
    """

    store: FrameStore
    valid: NDArray[np.bool_]
    ok: NDArray[np.bool_]
    origin_ns: int
    period_s: float
    _held: tuple[BiasEstimate, F64] | None = field(default=None, repr=False)

    def t(self) -> Any:
        """The stamps (N,): an array for a store held whole, else read on demand."""
        return column(self.store, "t_ns")

    def residual(self, a: int, b: int) -> F64:
        """measured − predicted, rows ``[a, b)`` (b - a, 6)."""
        out: F64 = self.store.read("wrench", a, b) - self.store.read("pred", a, b)
        return out

    def external(self, bias: BiasEstimate, a: int, b: int) -> F64:
        """The external wrench (residual less the tare ``bias``), rows ``[a, b)``
        (b - a, 6), sensor frame. Held whole, it is computed once per tare (read only)."""
        if self.store.whole:
            if self._held is None or self._held[0] is not bias:
                r = self.residual(0, self.store.n)
                t = self.store.read("t_ns", 0, self.store.n)
                self._held = (bias, bias.subtract_from(r, t, out=r, origin_ns=self.origin_ns))
            return self._held[1][max(0, a) : b]
        r = self.residual(a, b)
        return bias.subtract_from(r, self.store.read("t_ns", a, b), out=r, origin_ns=self.origin_ns)

    def residual_column(self) -> Any:
        """measured − predicted (N, 6) indexed as an array (read on demand from disk)."""
        if self.store.whole:
            return self.residual(0, self.store.n)
        return StoreColumn(self.store, self.residual)


@dataclass
class Compensation:
    """The tare, the events and the levels of one compensation of a session's frames.

    Attributes
    ----------
    frames : the frames compensated
    bias : the tare
    events : the contacts detected (rows of the frames)
    thresholds : the detection's levels
    free : (N,) bool, ok and farther than the margin from every event (collision-free)
    """

    frames: Residual
    bias: BiasEstimate
    events: list[Event]
    thresholds: Thresholds
    free: NDArray[np.bool_]

    @property
    def ok(self) -> NDArray[np.bool_]:
        """(N,) bool, valid and measured − predicted finite."""
        return self.frames.ok

    @property
    def ext(self) -> F64:
        """The external wrench (N, 6), sensor frame, of a session held whole."""
        return self.frames.external(self.bias, 0, self.frames.store.n)

    @property
    def mag(self) -> F64:
        """(N,) the smoothed |F_ext|, 0 where not ok."""
        return self.frames.store.read("mag", 0, self.frames.store.n)

    @property
    def held(self) -> F64:
        """(N,) |F_ext| averaged over the sustained scale, 0 where not ok."""
        return self.frames.store.read("mag_l", 0, self.frames.store.n)

    @cached_property
    def noise(self) -> tuple[ResidualStats, tuple[float, float]]:
        """:func:`residual_noise` of the external wrench on the collision-free frames."""
        return residual_noise(self.frames, self.bias, self.free)

    @property
    def sigma(self) -> tuple[float, float]:
        """Per-axis noise of the external force (N) and moment (N·m) on the collision-free
        frames: the mean over axes of 1.4826·MAD."""
        return self.noise[1]


def same_tare(a: BiasEstimate, b: BiasEstimate, noise_n: float) -> bool:
    """Two tares at the same knots whose forces differ by less than 1 % of the noise: the
    detection on either is the same (a second detection pass would change nothing)."""
    if a.windows_ns != b.windows_ns or a.values.shape != b.values.shape:
        return False
    return float(np.abs(a.values[:, :3] - b.values[:, :3]).max()) < 0.01 * noise_n


def quieter(again: Thresholds, first: Thresholds) -> bool:
    """Whether the levels from the noise away from the first pass's contacts are to be used:
    their noise is under :data:`QUIETER` of the first's and the on level lower. Contacts
    filling a large part of a session (up to half its stretches) lift the first estimate;
    the second detects with what the sensor and the compensation leave alone."""
    return again.noise_n < QUIETER * first.noise_n and again.on_n < first.on_n


def first_tare(
    t: Any,
    resid: Any,
    valid: NDArray[np.bool_],
    wins: list[tuple[int, int]],
    settings: PassSettings,
    identified: Callable[[Any], BiasEstimate] | None,
) -> BiasEstimate:
    """The first pass's tare of ``resid`` (N, 6) at stamps ``t`` (N,): each an array, or a
    column read on demand. Over the tare window when given; the identified bias and drift
    (``identified(t)``) for a short session without rest windows; else from the rest
    windows ``wins``."""
    if settings.bias_window_s is not None:
        a_s, b_s = settings.bias_window_s
        t0 = int(t[0])
        # the rows within a microsecond of the window, then the test on seconds, as given
        edges = [t0 + int(a_s * 1e9) - 1000, t0 + int(b_s * 1e9) + 1000]
        lo, hi = (int(x) for x in np.atleast_1d(t.searchsorted(edges)))
        t_rel = (np.asarray(t[lo:hi]) - t0) * 1e-9
        idx = np.flatnonzero((t_rel >= a_s) & (t_rel < b_s) & valid[lo:hi]) + lo
        if idx.size < 10:
            raise AnalysisError(
                f"--bias-window {a_s:g}:{b_s:g} holds {idx.size} valid frames; need at least 10"
            )
        return estimate_bias(t, resid, [(int(idx[0]), int(idx[-1]) + 1)], "given")
    short = (int(t[-1]) - int(t[0])) * 1e-9 < 1.5 * KNOT_S
    if identified is not None and not wins and short:
        return identified(t)
    return estimate_bias(t, resid, wins, settings.bias_mode, valid)


def retare(
    bias: BiasEstimate, events: list[Event], wins: list[tuple[int, int]], free: NDArray[np.bool_]
) -> bool:
    """Whether the tare is made again on collision-free frames only: a contact touches a
    rest window it used, or it tracks the bias through the motion; never a tare given or
    identified."""
    if bias.mode in ("identified", "given"):
        return False
    return any(not free[a:b].all() for a, b in wins) or (bias.mode == "tracked" and bool(events))


def compensate(
    frames: Residual,
    settings: PassSettings,
    identified: Callable[[Any], BiasEstimate] | None = None,
) -> Compensation:
    """Tare ``measured − predicted`` and detect contacts on it: a first pass on every frame,
    a second that tares on collision-free frames only when a contact touches what the tare
    used (:func:`retare`), and the levels again from the noise away from the contacts found
    (:func:`quieter`). ``identified``: the identified bias for stamps, when the robot was
    identified on the session (:func:`first_tare`)."""
    store, period_s = frames.store, frames.period_s
    t, v, n, ok = frames.t(), frames.valid, store.n, frames.ok
    wins: list[tuple[int, int]] = []
    if settings.bias_window_s is None:
        rs, re = runs_in(store, lambda a, b: store.read("rest", a, b))
        wins = split_windows(windows_of_runs(t, rs, re), t)
    resid = frames.residual_column()
    bias = first_tare(t, resid, v, wins, settings, identified)

    def detect(b: BiasEstimate, quiet: NDArray[np.bool_] | None = None) -> Any:
        return detect_in(
            store,
            lambda lo, hi: frames.external(b, lo, hi),
            ok,
            period_s,
            settings.detection,
            quiet,
        )

    events, thr = detect(bias)
    detected_on = bias  # the tare the stored magnitude and the events were taken with
    margin = margin_frames(period_s, settings.free_margin_s)
    free = ~near_events(events, n, margin)
    if retare(bias, events, wins, free):
        first = bias
        bias = estimate_bias(t, resid, wins, settings.bias_mode, v, free)
        if not same_tare(first, bias, thr.noise_n):
            events, thr = detect(bias)
            detected_on = bias
            free = ~near_events(events, n, margin)
    if events:  # the noise again, away from the contacts found, on the same smoothed force
        again = detect(detected_on, ok & free)
        if quieter(again[1], thr):
            events, thr = again
            free = ~near_events(events, n, margin)
    held = held_contacts(frames, settings, wins, thr, detect, detected_on)
    if held is not None:
        bias, events, thr = held
        free = ~near_events(events, n, margin)
    free &= ok
    return Compensation(frames, bias, events, thr, free)


def held_contacts(
    frames: Residual,
    settings: PassSettings,
    wins: list[tuple[int, int]],
    thr: Thresholds,
    detect: Callable[..., Any],
    detected_on: BiasEstimate,
) -> tuple[BiasEstimate, list[Event], Thresholds] | None:
    """The tare, events and levels of a session a contact holds for most of its length (a
    person guiding the arm by hand), or None when the passes before saw it right.

    A contact filling most of the half-second stretches lifts the noise they agree on (a
    hand of 6–15 N on 70 % of a session: 4–7 N, an on level of 25–40 N), and the tare's
    knots in the motion take its force for the bias. The rest windows (``wins``) hold
    neither: when the first pass's noise ``thr.noise_n`` is over :data:`HELD_LIFT` times
    theirs (on the magnitudes of the tare it detected on, ``detected_on``), the session is
    tared on its rest windows alone, detected with the rest windows' levels, tared again
    (with the knots) on the frames away from what that found, and detected once more on
    the rest windows' levels of that tare (the levels returned). That is kept when the
    frames in motion between the contacts found (the rest windows left out) are at least
    :data:`HELD_FREE_SHARE` of those in motion and as quiet as the rest (their noise at
    most :data:`HELD_QUIET` times the rest windows'): the model explains the motion there, and
    what lifted the noise stepped on and off with the contacts. A model's error in motion
    (always there, varying with the state) leaves its trace between the contacts, and the
    passes' own result stands. ``detect(bias, quiet)``: the passes' detection."""
    if not settings.held or not wins or settings.bias_window_s is not None:
        return None
    if detected_on.mode == "given":
        return None
    ok, n = frames.ok, frames.store.n
    rest = np.zeros(n, bool)
    for a, b in wins:
        rest[a:b] = True
    rest &= ok
    if int(rest.sum()) < 10:
        return None
    at_rest = detect(detected_on, rest)[1]  # the rest windows' noise, same magnitudes
    if thr.noise_n <= HELD_LIFT * at_rest.noise_n:
        return None
    t, resid, v = frames.t(), frames.residual_column(), frames.valid
    margin = margin_frames(frames.period_s, settings.free_margin_s)
    base = estimate_bias(t, resid, wins, settings.bias_mode, v, knot_s=None)
    detect(base)  # the magnitudes on the rest windows' tare
    events = detect(base, rest)[0]
    free = ok & ~near_events(events, n, margin)
    bias = estimate_bias(t, resid, wins, settings.bias_mode, v, free)
    detect(bias)
    events, levels = detect(bias, rest)
    # the frames in motion between the contacts (not the rest windows: what is asked is
    # whether the model explains the motion)
    moving = ok & ~rest
    between = moving & ~near_events(events, n, 0)
    count = int(between.sum())
    quiet = count >= max(10.0, HELD_FREE_SHARE * moving.sum())
    quiet = quiet and detect(bias, between)[1].noise_n <= HELD_QUIET * levels.noise_n
    if not quiet:
        detect(detected_on)  # the magnitudes back to the passes' own
        return None
    return bias, events, levels


def residual_noise(
    frames: Residual, bias: BiasEstimate, free: NDArray[np.bool_]
) -> tuple[ResidualStats, tuple[float, float]]:
    """The external wrench's RMS over the ``free`` (N,) frames (:class:`ResidualStats`) and
    its per-axis noise (force N, moment N·m: the mean over axes of 1.4826·MAD of evenly
    spread free frames; 0.2 N and 0.01 N·m with fewer than ten), a block at a time."""
    ms = np.zeros(6)
    count = 0
    pick = spread_rows(free, 200_000)
    sample = []
    for a, b in frames.store.blocks():
        e = frames.external(bias, a, b)
        ef = e[free[a:b]]
        ms += np.einsum("ij,ij->j", ef, ef)
        count += len(ef)
        sample.append(e[pick(a, b) - a])
    if count == 0:
        nan3 = np.full(3, np.nan)
        stats = ResidualStats(0, float("nan"), float("nan"), nan3, nan3)
    else:
        ms /= count
        stats = ResidualStats(
            count,
            float(np.sqrt(ms[:3].sum())),
            float(np.sqrt(ms[3:].sum())),
            np.sqrt(ms[:3]),
            np.sqrt(ms[3:]),
        )
    if count < 10:
        return stats, (0.2, 0.01)
    mad = robust_sigma(np.concatenate(sample))
    return stats, (float(np.mean(mad[:3])), float(np.mean(mad[3:])))
