"""What the exporters get of a session's frames: the frame table's columns (a block at a
time), and the rows the viewer and the report show of a long one."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ftlog.detect.compensate import BiasEstimate
from ftlog.detect.events import Event, Thresholds
from ftlog.engine.result import EventResult
from ftlog.timeline.frames import WRENCH_COLS, Frames

if TYPE_CHECKING:
    from ftlog.engine.run import Blocks

__all__ = [
    "VIEW_POINTS",
    "frame_columns",
    "spread_ranges",
    "table_batches",
    "view_rows",
]

F64 = NDArray[np.float64]


#: rows of the time series the viewer gets (every row within 0.5 s of an event besides)
VIEW_POINTS = 200_000


def frame_columns(
    frames: Frames, predicted: F64, external: F64, in_contact: NDArray[np.bool_]
) -> dict[str, NDArray[np.generic]]:
    """The frame table's columns (``schemas/frame_table.json``) as views of the arrays."""
    extra: dict[str, NDArray[np.generic]] = {}
    for i, c in enumerate(WRENCH_COLS):
        extra["pred_" + c] = predicted[:, i]
    for i, c in enumerate(WRENCH_COLS):
        extra["ext_" + c] = external[:, i]
    extra["in_contact"] = in_contact
    return frames.columns(extra)


def spread_ranges(lo: NDArray[np.intp], hi: NDArray[np.intp], most: int) -> NDArray[np.intp]:
    """Every k-th row of the union of the row ranges ``[lo, hi)``, k the least that keeps at
    most ``most`` of them (built range by range: no per-frame array)."""
    if not lo.size:
        return np.zeros(0, np.intp)
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    ends = np.maximum.accumulate(hi)
    new = np.concatenate(([True], lo[1:] > ends[:-1]))  # merged ranges start where a gap is
    mlo = lo[new]
    mhi = np.maximum.reduceat(ends, np.flatnonzero(new))
    size = np.maximum(mhi - mlo, 0)
    k = max(1, math.ceil(int(size.sum()) / max(most, 1)))
    before = np.concatenate(([0], np.cumsum(size)[:-1]))
    parts = [np.arange(a + (-int(c)) % k, b, k) for a, b, c in zip(mlo, mhi, before, strict=True)]
    return np.concatenate(parts).astype(np.intp)


def view_rows(
    blocks: Blocks,
    bias: BiasEstimate,
    thr: Thresholds,
    ok: NDArray[np.bool_],
    results: list[EventResult],
    joint_names: list[str],
    head: Frames,
) -> tuple[Frames, F64, F64, F64, F64, NDArray[np.bool_], list[EventResult]]:
    """The rows the viewer and the report get, at most about three times
    :data:`VIEW_POINTS` at any session length and number of events: every k-th row of the
    session, every k'-th row within 0.5 s of an event (all of them when they are few), and
    each event's first, last and peak rows; the events renumbered onto them. Returns the
    frames, their predicted and external wrench, both scales' magnitudes, which rows are
    in contact, and the events."""
    n = blocks.store.n
    step = max(1, math.ceil(n / VIEW_POINTS))
    t = blocks.t()
    if results:
        edges = t.searchsorted(
            np.array(
                [[r.t_start_ns - 500_000_000, r.t_end_ns + 500_000_000] for r in results],
                np.int64,
            ).ravel()
        ).reshape(-1, 2)
        ev = np.array([(r.event.start, r.event.end, r.event.peak) for r in results], np.intp)
        lo = np.minimum(edges[:, 0], ev[:, 0])
        hi = np.maximum(edges[:, 1], ev[:, 1])
        near = spread_ranges(lo.astype(np.intp), hi.astype(np.intp), VIEW_POINTS)
        marks = np.concatenate((ev[:, 0], ev[:, 1] - 1, ev[:, 2]))
    else:
        ev = np.zeros((0, 3), np.intp)
        near = marks = np.zeros(0, np.intp)
    rows = np.union1d(np.union1d(np.arange(0, n, step), near), marks).astype(np.intp)
    nj = len(joint_names)
    cat: dict[str, NDArray[Any]] = {  # filled a block at a time: no list of parts beside the result
        "t_ns": np.empty(len(rows), np.int64),
        "mag": np.empty(len(rows)),
        "mag_l": np.empty(len(rows)),
        **{k: np.empty((len(rows), 6)) for k in ("wrench", "pred", "e")},
        **{k: np.empty((len(rows), nj)) for k in ("q", "dq", "ddq")},
    }
    for a, b in blocks.store.blocks():
        i, j = int(np.searchsorted(rows, a)), int(np.searchsorted(rows, b))
        if i == j:
            continue
        sel = rows[i:j] - a
        for name in ("t_ns", "wrench", "q", "dq", "ddq", "pred", "mag", "mag_l"):
            cat[name][i:j] = blocks.store.read(name, a, b)[sel]
        cat["e"][i:j] = blocks.external(bias, a, b)[sel]
    # the view's rows inside each event, from the events' row ranges
    span = np.searchsorted(rows, ev[:, :2]) if len(ev) else np.zeros((0, 2), np.intp)
    cover = np.zeros(len(rows) + 1, np.int32)
    np.add.at(cover, span[:, 0], 1)
    np.add.at(cover, span[:, 1], -1)
    in_contact = np.cumsum(cover[:-1]) > 0
    frames = Frames(
        list(joint_names),
        cat["t_ns"],
        cat["wrench"],
        cat["q"],
        cat["dq"],
        cat["ddq"],
        blocks.valid[rows],
        head.accel,
        head.velocity_source,
        head.joint_period_s,
        head.n_gaps,
        head.sources,
        head.periods_ns,
    )
    local = []
    for r in results:
        e = r.event
        s, en, pk = np.searchsorted(rows, [e.start, e.end, e.peak])
        local.append(replace(r, event=Event(int(s), int(en), int(pk))))
    return frames, cat["pred"], cat["e"], cat["mag"], cat["mag_l"], in_contact, local


def table_batches(blocks: Blocks, like: Frames) -> Iterator[dict[str, NDArray[Any]]]:
    """The whole frame table (``schemas/frame_table.json``), a block at a time, as
    :func:`frame_columns` names its columns (``like``: frames of the session,
    for the joints' names): final once the blocks' events and tare are, before
    localization."""
    bias, st = blocks.bias, blocks.store
    assert bias is not None, "table_batches of blocks not yet analyzed"
    ev = np.array([(e.start, e.end) for e in blocks.events], np.intp).reshape(-1, 2)
    last_end = np.maximum.accumulate(ev[:, 1]) if len(ev) else ev[:, 1]  # (events sorted)
    for a0, b0 in st.blocks():
        fr = replace(
            like,
            t_ns=st.read("t_ns", a0, b0),
            wrench=st.read("wrench", a0, b0),
            q=st.read("q", a0, b0),
            dq=st.read("dq", a0, b0),
            ddq=st.read("ddq", a0, b0),
            valid=blocks.valid[a0:b0],
        )
        contact = np.zeros(b0 - a0, bool)
        # the events that reach into [a0, b0): started before b0, not all ended by a0
        first = int(np.searchsorted(last_end, a0, side="right"))
        for s0, e0 in ev[first : int(np.searchsorted(ev[:, 0], b0))]:
            contact[max(s0, a0) - a0 : max(min(e0, b0) - a0, 0)] = True
        yield frame_columns(fr, st.read("pred", a0, b0), blocks.external(bias, a0, b0), contact)
