"""ftlog.parallel's block threads and ftlog.rows' row tests."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from ftlog import parallel
from ftlog.parallel import map_forked, run_blocks
from ftlog.rows import finite_rows, row_norms, rows_within


@pytest.fixture
def two_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FTLOG_THREADS", "2")


@pytest.mark.usefixtures("two_threads")
def test_blocks_run_on_the_same_threads_call_after_call() -> None:
    names: list[set[str]] = []
    for _ in range(3):
        seen: set[str] = set()
        lock = threading.Lock()

        def one(_s: int, seen: set[str] = seen, lock: threading.Lock = lock) -> None:
            with lock:
                seen.add(threading.current_thread().name)

        run_blocks(one, range(8))
        names.append(seen)
    assert all(n <= names[0] | names[1] | names[2] for n in names)
    assert len(names[0] | names[1] | names[2]) <= 2  # two threads, started once
    assert all(n.startswith("ftlog-block") for n in names[0])


@pytest.mark.usefixtures("two_threads")
def test_blocks_within_a_block_run_in_order_on_its_thread() -> None:
    """A block that runs blocks of its own (a column's filter on a thread, its rows in
    blocks) runs them itself, in order: waiting on the pool from within could wait for
    ever with every thread waiting."""
    order: dict[int, list[int]] = {0: [], 1: [], 2: []}

    def outer(s: int) -> None:
        here = threading.current_thread().name

        def inner(k: int) -> None:
            assert threading.current_thread().name == here
            order[s].append(k)

        run_blocks(inner, range(5))

    run_blocks(outer, range(3))
    assert order == {s: [0, 1, 2, 3, 4] for s in range(3)}


@pytest.mark.usefixtures("two_threads")
def test_the_first_error_is_raised_after_every_block_ended() -> None:
    done: list[int] = []

    def one(s: int) -> None:
        if s in (1, 3):
            raise ValueError(f"block {s}")
        done.append(s)

    with pytest.raises(ValueError, match="block 1"):
        run_blocks(one, range(6))
    assert sorted(done) == [0, 2, 4, 5]


def test_a_changed_thread_count_starts_the_threads_again(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FTLOG_THREADS", "2")
    run_blocks(lambda s: None, range(4))
    assert parallel._BLOCKS.size == 2
    monkeypatch.setenv("FTLOG_THREADS", "3")
    run_blocks(lambda s: None, range(4))
    assert parallel._BLOCKS.size == 3
    monkeypatch.setenv("FTLOG_THREADS", "1")
    seen: list[str] = []
    run_blocks(lambda s: seen.append(threading.current_thread().name), range(3))
    assert seen == [threading.current_thread().name] * 3  # one thread: this one


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
@pytest.mark.usefixtures("two_threads")
def test_a_forked_child_runs_blocks_on_threads_of_its_own() -> None:
    """The parent's pool has threads that a forked child does not: the child starts its
    own (it would otherwise wait for ever on work queued to no thread)."""
    run_blocks(lambda s: None, range(4))  # the parent's threads, started

    def child(k: int) -> int:
        out = np.zeros(8)

        def one(s: int) -> None:
            out[s] = s * k

        run_blocks(one, range(8))
        return int(out.sum())

    assert map_forked(child, [1, 2]) == [28, 56]


@pytest.mark.usefixtures("two_threads")
def test_pipelined_produces_beside_the_consumer_and_keeps_the_order() -> None:
    """Each item produced on a block thread while this thread consumes the one before:
    the results in order, every produce on the pool and every consume here."""
    here = threading.current_thread().name
    where: list[tuple[str, str]] = []

    def produce(x: int) -> int:
        where.append(("produce", threading.current_thread().name))
        return x * x

    def consume(x: int, sq: int) -> int:
        where.append(("consume", threading.current_thread().name))
        return sq + x

    assert parallel.pipelined(produce, consume, list(range(6))) == [x * x + x for x in range(6)]
    assert all(n.startswith("ftlog-block") for k, n in where if k == "produce")
    assert all(n == here for k, n in where if k == "consume")


@pytest.mark.usefixtures("two_threads")
@pytest.mark.parametrize("fails", ["produce", "consume"])
def test_pipelined_raises_the_first_error_after_the_item_in_hand(fails: str) -> None:
    """An error in either stage is raised here, and no produce is left running."""
    running = threading.Event()

    def produce(x: int) -> int:
        running.set()
        if fails == "produce" and x == 2:
            raise ValueError("produce 2")
        running.clear()
        return x

    def consume(x: int, got: int) -> int:
        if fails == "consume" and x == 1:
            raise ValueError("consume 1")
        return got

    with pytest.raises(ValueError, match="produce 2" if fails == "produce" else "consume 1"):
        parallel.pipelined(produce, consume, list(range(5)))
    assert fails == "produce" or not running.is_set()


def test_pipelined_on_one_thread_runs_in_order_here(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FTLOG_THREADS", "1")
    here = threading.current_thread().name
    seen: list[str] = []

    def produce(x: int) -> int:
        seen.append(threading.current_thread().name)
        return x + 1

    assert parallel.pipelined(produce, lambda x, y: (x, y), [3, 4]) == [(3, 4), (4, 5)]
    assert seen == [here, here]


def test_finite_rows_and_rows_within_match_numpy_reductions() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal((1000, 6))
    x[rng.integers(0, 1000, 40), rng.integers(0, 6, 40)] = np.nan
    x[5, 2], x[7, 0] = np.inf, -np.inf
    x[9, :2] = 1e308  # finite values whose sum overflows: finite rows
    x[11, :3] = [np.inf, -np.inf, 1.0]  # infinities whose sum is NaN
    np.testing.assert_array_equal(finite_rows(x), np.isfinite(x).all(axis=1))
    assert finite_rows(x)[9] and not finite_rows(x)[11]
    np.testing.assert_array_equal(finite_rows(x[:, 3:]), np.isfinite(x[:, 3:]).all(axis=1))
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(rows_within(x, 1.5), (np.abs(x) < 1.5).all(axis=1))
    empty = np.zeros((4, 0))
    assert finite_rows(empty).all() and rows_within(empty, 1.0).all()
    f = x[:, :3]  # NaN, ±inf and squares that overflow among them
    with np.errstate(over="ignore", invalid="ignore"):
        np.testing.assert_array_equal(row_norms(f), np.linalg.norm(f, axis=1))
    assert row_norms(np.zeros((0, 3))).shape == (0,)
    v = rng.standard_normal((4, 5, 3))  # stacks of vectors too
    np.testing.assert_array_equal(row_norms(v), np.linalg.norm(v, axis=-1))
