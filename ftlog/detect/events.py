"""Collision detection on the external force magnitude: hysteresis, minimum duration, merging.

The force is first smoothed by a centred moving average of ``smooth_s`` (5 ms: it takes the
white sensor noise down by √5 and leaves a 150 ms contact untouched). Defaults come from the
noise itself: ``noise_n`` is the RMS norm of the smoothed force's noise, per axis from the
median over half-second stretches of each stretch's median deviation from the session's
level (contacts fill a minority of the stretches, so they do not move it; see
:func:`noise_of_sample`); the on level is ``max(on_sigma · noise_n, on_min_n)`` and the off
level half of it. An event starts where |F| rises above the off level on its way to the on
level and ends where it falls back below the off level (the vectorized equivalent of a
hysteresis state machine: runs above *off* that contain a sample above *on*, where runs
closer than ``merge_s`` count as one, see :func:`reaching`). Events closer than ``merge_s``
(0.2 s) are merged — one physical contact whose force bounces or sticks and
slips around the levels is one event — then events shorter than ``min_duration_s`` dropped.
Every duration is in seconds and becomes samples of the session's own frame period (at
least one), so the same settings hold from 50 Hz to 10 kHz.

A second, sustained scale sees light pushes that last: the force averaged over
``sustain_s`` (0.1 s, √20 less white noise than the 5 ms smoothing), with levels from its
own noise (at least half ``on_min_n``), its runs held ``sustain_min_s``. Such an event joins
the short scale's events it overlaps (one push whose swings the short scale saw in parts),
and stands alone when the short scale's magnitude peaks at ``on_min_n`` inside it
(:func:`with_sustained`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftlog.parallel import run_blocks
from ftlog.timeline.store import FrameStore, MemoryStore, column

__all__ = [
    "MAX_ABOVE_SHARE",
    "NOISE_BIN_ROWS",
    "NOISE_BIN_S",
    "NOISE_MIN_BINS",
    "DetectionSettings",
    "Event",
    "Thresholds",
    "detect",
    "detect_in",
    "events_in",
    "events_of_runs",
    "levels",
    "magnitude",
    "margin_frames",
    "median_period_s",
    "moving_average",
    "moving_averages",
    "near_events",
    "noise_level",
    "noise_of_sample",
    "reaching",
    "robust_sigma",
    "runs_in",
    "smooth_samples",
    "spread_rows",
    "sustain_samples",
    "sustained",
    "sustained_levels",
    "thin",
    "thresholds",
    "true_runs",
    "window_ns",
    "with_sustained",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class DetectionSettings:
    """Detection options; ``None`` thresholds are chosen from the noise."""

    on_n: float | None = None
    off_n: float | None = None
    on_sigma: float = 6.0
    on_min_n: float = 1.5
    min_duration_s: float = 0.02
    merge_s: float = 0.2  # one physical contact: a push that bounces or sticks and slips
    smooth_s: float = 0.005
    #: the sustained scale: the force averaged over this long (s) finds a light push that
    #: lasts (its noise is √(sustain_s / smooth_s) lower) ...
    sustain_s: float = 0.1
    #: ... when it lasts this long (s) at that scale
    sustain_min_s: float = 0.3


@dataclass(frozen=True)
class Thresholds:
    """The levels in force (N) and the noise figure they came from."""

    on_n: float
    off_n: float
    noise_n: float
    smooth_samples: int
    #: the same for the sustained scale (the force averaged over ``sustain_s``)
    sustain_on_n: float = float("nan")
    sustain_off_n: float = float("nan")
    sustain_noise_n: float = float("nan")
    sustain_samples: int = 0
    sustain_s: float = 0.0
    sustain_min_s: float = 0.0
    #: the least peak (N, short scale) of an event the sustained scale alone found
    sustain_floor_n: float = 0.0


@dataclass(frozen=True)
class Event:
    """A detected contact: half-open frame index window ``[start, end)`` and its peak."""

    start: int
    end: int
    peak: int


def window_ns(t_ns: Any, start: int, end: int) -> tuple[int, int]:
    """The frames ``[start, end)`` of stamps ``t_ns`` as a half-open window of time, ns:
    from the first frame's stamp to just past the last's (an event's, as every output
    states it)."""
    return int(t_ns[start]), int(t_ns[end - 1]) + 1


def moving_average(x: F64, n: int) -> F64:
    """Centred moving average over ``2 (n // 2) + 1`` samples along axis 0 (edges: the part
    of the window inside the signal)."""
    return moving_averages(x, [n])[0]


def moving_averages(x: F64, ns: list[int]) -> list[F64]:
    """:func:`moving_average` of ``x`` (N,) or (N, C) over each of ``ns``, from one running
    sum (all columns at once; the windows on threads)."""
    length = len(x)
    c = np.empty((length + 1, *x.shape[1:]))
    c[0] = 0.0
    np.cumsum(x, axis=0, out=c[1:])
    outs = [x] * len(ns)

    def one(k: int) -> None:
        n = ns[k]
        if n <= 1:
            outs[k] = np.array(x, dtype=np.float64)
            return
        h = n // 2
        w = 2 * h + 1
        out = np.empty(x.shape)
        if length >= w:  # full windows by slices, no gathers
            core = out[h : length - h]
            np.subtract(c[w:], c[: length + 1 - w], out=core)
            core /= w
            edge = np.concatenate((np.arange(h), np.arange(length - h, length)))
        else:
            edge = np.arange(length)
        if edge.size:
            lo = np.clip(edge - h, 0, length)
            hi = np.clip(edge + h + 1, 0, length)
            k_n = (hi - lo).astype(np.float64)
            out[edge] = (c[hi] - c[lo]) / (k_n[:, None] if x.ndim > 1 else k_n)
        outs[k] = out

    run_blocks(one, range(len(ns)))
    return outs


def magnitude(f: F64) -> F64:
    """Row norms of ``f`` (N, 3)."""
    out: F64 = np.sqrt(np.einsum("ij,ij->i", f, f))
    return out


def true_runs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Starts and ends (half-open) of the runs of True in ``mask`` (N,). In int8 throughout:
    a list's 0 would make the edges int64, 16 bytes a frame (460 MiB on 8 hours at 1 kHz)."""
    pad = np.zeros(1, np.int8)
    edges = np.diff(np.concatenate((pad, mask.astype(np.int8), pad)))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def thin(x: NDArray[Any], max_rows: int = 200_000) -> NDArray[Any]:
    """At most about ``max_rows`` evenly spaced rows of ``x`` (every k-th; all when fewer)."""
    return x[:: max(1, -(-len(x) // max_rows))]


def robust_sigma(x: F64, max_samples: int = 100_000) -> F64:
    """Per-column 1.4826 · median absolute deviation of ``x`` (N, C), from at most
    ``max_samples`` evenly spaced rows (a median needs no more)."""
    cols = np.ascontiguousarray(thin(x, max_samples).T)  # a median per contiguous row: faster
    dev = np.abs(cols - np.median(cols, axis=1)[:, None])
    out: F64 = np.median(dev, axis=1) * 1.4826
    return out


#: noise is measured per stretch of at least this long (s) holding at least NOISE_BIN_ROWS
#: (shorter than contacts, so that a contact fills whole stretches: with 1 s, pushes of 3 s
#: filling 37 % of a session touched half the stretches)
NOISE_BIN_S = 0.5
NOISE_BIN_ROWS = 25
#: fewer stretches than this: the session's MAD as it is
NOISE_MIN_BINS = 8


def noise_level(force: F64, ok: NDArray[np.bool_], t_ns: NDArray[np.int64]) -> float:
    """RMS norm of the noise of ``force`` (N, 3) over ``ok`` frames stamped ``t_ns`` (N,):
    :func:`noise_of_sample` of at most 100 000 evenly spaced of them."""
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return 0.0
    pick = thin(idx, 100_000)  # no full copy: the medians need no more rows
    return noise_of_sample(force[pick], t_ns[pick])


def noise_of_sample(f: F64, t_ns: NDArray[np.int64]) -> float:
    """RMS norm of the noise of the force rows ``f`` (n, 3) stamped ``t_ns`` (n,, sorted):
    per axis, 1.4826 × the median over stretches of time (at least :data:`NOISE_BIN_S` s
    and :data:`NOISE_BIN_ROWS` rows) of each stretch's median deviation from the level the
    stretches' medians agree on (their median). Contacts stay out of it while they fill
    fewer than half the stretches, where the plain median absolute deviation rose with them
    (two light pushes of 3 s in 20 s lifted it 1.3×, and the pushes went under the
    threshold it set); slow compensation errors, which the threshold must clear, stay in
    it."""
    n = len(f)
    if n == 0:
        return 0.0
    span_s = (int(t_ns[-1]) - int(t_ns[0])) * 1e-9
    width = max(NOISE_BIN_S, NOISE_BIN_ROWS * span_s / n)
    bins = ((t_ns - t_ns[0]) // max(1, round(width * 1e9))).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(bins) > 0])
    counts = np.diff(np.r_[starts, n])
    full = counts >= NOISE_BIN_ROWS // 2
    if int(full.sum()) < NOISE_MIN_BINS:
        return float(np.linalg.norm(robust_sigma(f, n)))
    row = np.repeat(np.arange(len(starts)), counts)  # each row's stretch, and place in it
    col = np.arange(n) - starts[row]
    grid = np.full((len(starts), int(counts.max())), np.inf)
    lo, hi, rows = (counts - 1) // 2, counts // 2, np.arange(len(starts))

    def stretch_medians(x: F64) -> F64:
        grid[row, col] = x
        grid.sort(axis=1)  # each stretch sorted, its padding (inf) last
        out: F64 = (0.5 * (grid[rows, lo] + grid[rows, hi]))[full]
        return out

    sig = np.empty(3)
    for c in range(3):
        level = float(np.median(stretch_medians(f[:, c])))  # the level the stretches agree on
        sig[c] = 1.4826 * float(np.median(stretch_medians(np.abs(f[:, c] - level))))
    return float(np.sqrt(np.sum(sig**2)))


def detect(
    t_ns: NDArray[np.int64],
    force: F64,
    ok: NDArray[np.bool_],
    settings: DetectionSettings,
    quiet: NDArray[np.bool_] | None = None,
) -> tuple[list[Event], Thresholds, F64]:
    """Find contacts in arrays held whole: :func:`detect_in` over them as one block.

    Parameters
    ----------
    t_ns : (N,) int64
    force : (N, 3), external force in the sensor frame
    ok : (N,) bool, frames that may be analyzed (NaN-free, joint state known)
    quiet : (N,) bool, optional
        The frames the noise is measured on (default ``ok``): those away from the
        contacts a first pass found.

    Returns
    -------
    events : list of Event
    thresholds : Thresholds
    magnitude : (N,) smoothed |F|, 0 where not ok
    """
    store = MemoryStore(t_ns, {})
    events, thr = detect_in(
        store, lambda a, b: force[a:b], ok, median_period_s(t_ns), settings, quiet
    )
    return events, thr, store.read("mag", 0, len(t_ns))


def spread_rows(mask: NDArray[np.bool_], max_rows: int) -> Callable[[int, int], Any]:
    """The rows of ``mask`` (N,) that :func:`thin` of its indices keeps (every k-th), asked
    for a block ``[a, b)`` at a time and in order."""
    total = int(np.count_nonzero(mask))
    k = max(1, -(-total // max_rows))
    state = {"seen": 0}

    def rows(a: int, b: int) -> NDArray[np.intp]:
        local = np.flatnonzero(mask[a:b])
        rank = state["seen"] + np.arange(local.size)
        state["seen"] += local.size
        return local[rank % k == 0] + a  # type: ignore[no-any-return]

    return rows


def runs_in(
    store: FrameStore, mask_of: Callable[[int, int], NDArray[np.bool_]]
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Starts and ends (half-open, rows of the store) of the runs of True of a per-frame
    mask given a block at a time (``mask_of(a, b)``: rows ``[a, b)``)."""
    blocks = store.blocks()
    if len(blocks) == 1:
        a, b = blocks[0]
        s, e = true_runs(mask_of(a, b))
        return (s + a).astype(np.intp), (e + a).astype(np.intp)
    starts: list[NDArray[np.intp]] = []
    ends: list[NDArray[np.intp]] = []
    prev = 0
    for a, b in blocks:
        m = mask_of(a, b).astype(np.int8)
        d = np.diff(np.concatenate(([prev], m)))
        starts.append(np.flatnonzero(d == 1) + a)
        ends.append(np.flatnonzero(d == -1) + a)
        prev = int(m[-1]) if m.size else prev
    if prev:
        ends.append(np.array([store.n]))
    s = np.concatenate(starts) if starts else np.zeros(0, np.intp)
    e = np.concatenate(ends) if ends else np.zeros(0, np.intp)
    return s.astype(np.intp), e.astype(np.intp)


def detect_in(
    store: FrameStore,
    force_of: Callable[[int, int], F64],
    ok: NDArray[np.bool_],
    period_s: float,
    settings: DetectionSettings,
    quiet: NDArray[np.bool_] | None = None,
) -> tuple[list[Event], Thresholds]:
    """Find contacts in the external force of a store's frames, a block at a time, at both
    scales: the smoothing read with a halo, the noise from the same evenly spread frames of
    ``quiet`` (default ``ok``), the runs carried across blocks.

    Parameters
    ----------
    store : the frames (their ``t_ns``); the smoothed magnitudes are put in it as columns
        ``mag`` and ``mag_l`` (N,), 0 where not ok
    force_of : rows ``[a, b)`` of the external force, sensor frame: (b - a, 3) or more
        columns, of which the first three are taken
    ok : (N,) bool, frames that may be analyzed (NaN-free, joint state known)
    period_s : the frames' median period, s
    quiet : (N,) bool, optional
        The frames the noise is measured on: those away from the contacts a first pass
        found. With it, the magnitudes a pass without it stored (the same force) are used
        as they are.
    """
    st = settings
    n_s, n_l = smooth_samples(period_s, st), sustain_samples(period_s, st)
    h = max(n_s, n_l) // 2
    n = store.n
    pick = spread_rows(ok if quiet is None else quiet, 100_000)
    sample: list[tuple[F64, F64]] = []
    t_sample: list[NDArray[np.int64]] = []
    for i, (a, b) in enumerate(store.blocks()):
        lo, hi = max(0, a - h), min(n, b + h)
        f = force_of(lo, hi)[:, :3]
        okb = ok[lo:hi]
        if not okb.all():
            f = np.where(okb[:, None], f, 0.0)
        fs, fl = (x[a - lo : a - lo + (b - a)] for x in moving_averages(f, [n_s, n_l]))
        if quiet is None:  # a pass for the noise alone finds the magnitudes stored already
            for key, x in (("mag", fs), ("mag_l", fl)):
                store.put(key, np.where(ok[a:b], magnitude(x), 0.0), i == 0)
        rows = pick(a, b) - a
        sample.append((fs[rows], fl[rows]))
        t_sample.append(store.read("t_ns", a, b)[rows])
    t_s = np.concatenate(t_sample) if t_sample else np.zeros(0, np.int64)
    t = column(store, "t_ns")
    noises = [0.0, 0.0]

    def measure(k: int) -> None:  # both scales' noise at once (sorts: without the GIL)
        f_s = np.concatenate([x[k] for x in sample]) if sample else np.zeros((0, 3))
        noises[k] = noise_of_sample(f_s, t_s)

    run_blocks(measure, range(2))
    noise, noise_l = noises
    on, off = levels(noise, st)
    on_l, off_l = sustained_levels(noise_l, st)
    n_ok = int(ok.sum())
    events = events_in(store, t, "mag", n_ok, on, off, st)
    held = events_in(store, t, "mag_l", n_ok, on_l, off_l, sustained(st))
    thr = thresholds(st, (on, off, noise, n_s), (on_l, off_l, noise_l, n_l))
    events = with_sustained(
        t, events, held, n_l // 2, st.merge_s, lambda a, b: store.read("mag", a, b), thr
    )
    return events, thr


def events_in(
    store: FrameStore,
    t: Any,
    key: str,
    n_ok: int,
    on: float,
    off: float,
    settings: DetectionSettings,
) -> list[Event]:
    """The events of the store's magnitude column ``key`` (stamps ``t``: its ``t_ns``
    column): runs above ``off`` that reach ``on`` (``n_ok``: the frames that may be
    analyzed, for :func:`reaching`)."""
    starts, ends = runs_in(store, lambda a, b: store.read(key, a, b) > off)
    if not starts.size:
        return []
    if store.whole:
        mag = store.read(key, 0, store.n)
        cmax = np.maximum.reduceat(mag, starts)
        peaks = np.array([a + np.argmax(mag[a:b]) for a, b in zip(starts, ends, strict=True)])
    else:
        runs = [store.read(key, a, b) for a, b in zip(starts, ends, strict=True)]
        cmax = np.array([r.max() for r in runs])
        peaks = np.array(
            [a + int(np.argmax(r)) for a, r in zip(starts, runs, strict=True)], np.intp
        )
    keep = reaching(t, starts, ends, cmax, on, settings.merge_s, n_ok)
    starts, ends, cmax, peaks = starts[keep], ends[keep], cmax[keep], peaks[keep]
    return events_of_runs(t, starts, ends, cmax, peaks, settings)


def thresholds(
    settings: DetectionSettings,
    short: tuple[float, float, float, int],
    held: tuple[float, float, float, int],
) -> Thresholds:
    """The :class:`Thresholds` of both scales: (on, off, noise, samples) of each, and the
    least peak of an event the sustained scale alone finds: ``on_min_n``, or the on level
    when that is lower (set by the user)."""
    floor = min(short[0], settings.on_min_n)
    return Thresholds(*short, *held, settings.sustain_s, settings.sustain_min_s, floor)


def sustain_samples(period_s: float, settings: DetectionSettings) -> int:
    """The sustained scale's averaging window in frames of ``period_s`` (at least one)."""
    return max(1, round(settings.sustain_s / period_s))


def sustained(settings: DetectionSettings) -> DetectionSettings:
    """The settings the sustained scale's events are cut with: its minimum duration, and
    the merge gap less the averaging's window (averaging over ``sustain_s`` narrows every
    gap by about that much: two contacts 0.25 s apart came out as one)."""
    return replace(
        settings,
        min_duration_s=settings.sustain_min_s,
        merge_s=max(0.0, settings.merge_s - settings.sustain_s),
    )


def sustained_levels(noise: float, settings: DetectionSettings) -> tuple[float, float]:
    """The sustained scale's on and off levels (N) for its force noise ``noise`` (N): as
    :func:`levels`, with half the floor (a force held for ``sustain_min_s`` is seen over
    many independent frames: 1 N held for a third of a second is a contact, a single
    sample of 1 N is not)."""
    return levels(noise, replace(settings, on_min_n=0.5 * settings.on_min_n))


def with_sustained(
    t_ns: Any,
    events: list[Event],
    held: list[Event],
    halo: int,
    merge_s: float,
    mag_of: Callable[[int, int], F64],
    thr: Thresholds,
) -> list[Event]:
    """The events of both scales as one list: a sustained event ``held`` (averaged over
    ``2 halo + 1`` frames, so its run is ``halo`` frames longer at either end than the
    force it saw; these are cut) joins every event it overlaps or comes closer than
    ``merge_s`` to (the parts of a light push the short scale saw are one contact), and
    one that meets none is a contact the short scale missed, when the short scale's
    magnitude (``mag_of(a, b)``, rows ``[a, b)``) peaks at ``thr.sustain_floor_n`` or more
    inside it (a
    slow compensation error of a badly modelled robot, below a newton, is no contact). A
    joined event keeps the peak of its strongest part; one of the sustained scale alone
    takes the short scale's peak inside it."""
    if not held:
        return events
    cut = [Event(e.start + halo, e.end - halo, e.peak) for e in held if e.end - e.start > 2 * halo]
    spans = sorted(
        [(e.start, e.end, e, True) for e in events] + [(e.start, e.end, e, False) for e in cut],
        key=lambda x: (x[0], x[1]),
    )
    out: list[Event] = []
    group: list[tuple[int, int, Event, bool]] = []

    def close() -> None:
        a, b = group[0][0], max(g[1] for g in group)
        short = [g[2] for g in group if g[3]]
        if short:
            strongest = max(short, key=lambda e: float(mag_of(e.peak, e.peak + 1)[0]))
            out.append(Event(a, b, strongest.peak) if len(group) > 1 else short[0])
            return
        m = mag_of(a, b)
        if float(m.max()) >= thr.sustain_floor_n:
            out.append(Event(a, b, a + int(np.argmax(m))))

    n = len(t_ns)
    for span in spans:
        if group:
            end = max(g[1] for g in group)
            gap = (int(t_ns[min(span[0], n - 1)]) - int(t_ns[end - 1])) * 1e-9
            if span[0] >= end and gap >= merge_s:
                close()
                group = []
        group.append(span)
    if group:
        close()
    return out


def smooth_samples(period_s: float, settings: DetectionSettings) -> int:
    """The smoothing window in frames of ``period_s`` (at least one)."""
    return max(1, round(settings.smooth_s / period_s))


def levels(noise: float, settings: DetectionSettings) -> tuple[float, float]:
    """The on and off levels (N) for a smoothed force noise ``noise`` (N)."""
    on = (
        settings.on_n
        if settings.on_n is not None
        else max(settings.on_sigma * noise, settings.on_min_n)
    )
    return on, (settings.off_n if settings.off_n is not None else 0.5 * on)


#: runs above the off level filling more of the session than this are tested one by one
MAX_ABOVE_SHARE = 0.5


def reaching(
    t_ns: Any,
    starts: NDArray[np.intp],
    ends: NDArray[np.intp],
    cmax: F64,
    on: float,
    merge_s: float,
    n_ok: int,
) -> NDArray[np.bool_]:
    """Which runs ``[starts, ends)`` above the off level (maxima ``cmax``) are contact: runs
    closer than ``merge_s`` to the next form a group (one contact whose force dips below the
    off level between them), and every run of a group whose maximum passes ``on`` is kept.
    Tested run by run, a light push whose force swings around the levels lost the runs
    that did not pass ``on``, and the rest, farther apart than ``merge_s``, came out as
    several events. When the runs fill more than :data:`MAX_ABOVE_SHARE` of the ``n_ok``
    frames, the off level does not part contact from the rest (a compensation not yet
    right, as identification's first round sees it): groups would chain through the
    session, so each run is tested on its own. ``t_ns``: an array or a column read on
    demand."""
    if starts.size == 0:
        return np.zeros(0, bool)
    if int(np.sum(ends - starts)) > MAX_ABOVE_SHARE * n_ok:
        alone: NDArray[np.bool_] = cmax > on
        return alone
    n = len(t_ns)
    first = np.ones(starts.size, bool)
    if starts.size > 1:
        gap = (t_ns[np.minimum(starts[1:], n - 1)] - t_ns[ends[:-1] - 1]) * 1e-9
        first[1:] = gap >= merge_s
    group = np.cumsum(first) - 1
    out: NDArray[np.bool_] = np.maximum.reduceat(cmax, np.flatnonzero(first))[group] > on
    return out


def events_of_runs(
    t_ns: Any,
    starts: NDArray[np.intp],
    ends: NDArray[np.intp],
    cmax: F64,
    peaks: NDArray[np.intp],
    settings: DetectionSettings,
) -> list[Event]:
    """Events from the runs ``[starts, ends)`` above the off level that reach the on level
    (their maxima ``cmax`` at ``peaks``): runs closer than ``merge_s`` merged, then events
    shorter than ``min_duration_s`` dropped. ``t_ns``: the stamps, an array or a column
    read on demand (indexing by arrays and integers)."""
    n = len(t_ns)
    if starts.size > 1:
        gap = (t_ns[np.minimum(starts[1:], n - 1)] - t_ns[ends[:-1] - 1]) * 1e-9
        join = gap < settings.merge_s
        first = np.concatenate(([True], ~join))
        last = np.concatenate((~join, [True]))
        group = np.cumsum(first) - 1
        best = np.full(int(group[-1]) + 1, -1)
        for i, g in enumerate(group):  # the first run holding the merged event's maximum
            if best[g] < 0 or cmax[i] > cmax[best[g]]:
                best[g] = i
        starts, ends, peaks = starts[first], ends[last], peaks[best]
    events = []
    for a, b, p in zip(starts, ends, peaks, strict=True):
        if (int(t_ns[int(b) - 1]) - int(t_ns[int(a)])) * 1e-9 < settings.min_duration_s:
            continue
        events.append(Event(int(a), int(b), int(p)))
    return events


def median_period_s(t_ns: NDArray[np.int64], max_steps: int | None = None) -> float:
    """The median frame period (s) of ``t_ns`` (N,); 1 ms for fewer than two frames. With
    ``max_steps``, from the steps between every k-th frame (k chosen so that at most
    ``max_steps`` remain), divided by k: no whole-length temporaries for a long session."""
    if len(t_ns) < 2:
        return 1e-3
    k = max(1, len(t_ns) // max_steps) if max_steps else 1
    return float(np.median(np.diff(t_ns[::k]))) / k * 1e-9


def margin_frames(period_s: float, margin_s: float) -> int:
    """``margin_s`` in frames of ``period_s`` (a median frame period, s)."""
    return round(margin_s / max(period_s, 1e-6))


def near_events(events: list[Event], n: int, margin: int) -> NDArray[np.bool_]:
    """Frames (n,) inside an event or within ``margin`` frames of one."""
    out = np.zeros(n, bool)  # a byte a frame: no counter array beside it
    for e in events:
        out[max(0, e.start - margin) : max(0, min(n, e.end + margin))] = True
    return out
