"""The driver's loop scheduling: every item handed out once, own shares front to back."""

import numba
import numpy as np
import pytest
from numba import njit, prange

from fdem_core.scheduling import COUNTER_STRIDE, fetch_add, reset_shares, take_item


@njit
def _fetch_add_twice(counter):
    first = fetch_add(counter, 1, 5)
    second = fetch_add(counter, 1, -2)
    return first, second


def test_fetch_add_returns_the_value_before_and_adds():
    counter = np.array([7, 10, 3], dtype=np.int64)
    assert _fetch_add_twice(counter) == (10, 15)
    assert counter.tolist() == [7, 13, 3]


@njit
def _draws_in_order(order, n_workers, n_items):
    """Serial emulation of the workers: ``order[k]`` is the worker making the k-th draw (a
    worker already done is skipped). Returns, per item, the worker that got it (-1 none) and
    the draw number, the items handed out twice, and each worker's last ``visit`` (
    ``n_workers`` once it found every share exhausted)."""
    counters = np.zeros(2 * n_workers * COUNTER_STRIDE, dtype=np.int64)
    reset_shares(counters, 1, n_workers)
    visit = np.zeros(n_workers, dtype=np.int64)
    taker = np.full(n_items, -1, dtype=np.int64)
    taken_at = np.full(n_items, -1, dtype=np.int64)
    duplicates = 0
    for k in range(order.shape[0]):
        worker = order[k]
        if visit[worker] >= n_workers:
            continue  # done
        item, visit[worker] = take_item(counters, 1, worker, visit[worker], n_workers, n_items)
        if item < 0:
            continue
        if taker[item] >= 0:
            duplicates += 1
        taker[item] = worker
        taken_at[item] = k
    return taker, taken_at, duplicates, visit


@pytest.mark.parametrize("n_workers, n_items", [(1, 5), (2, 0), (2, 1), (2, 7), (2, 100),
                                                (3, 2), (3, 31), (4, 64)])
def test_every_item_is_handed_out_exactly_once_however_the_draws_interleave(n_workers, n_items):
    rng = np.random.default_rng(n_workers * 1000 + n_items)
    for trial in range(20):
        # Random interleavings, some with one worker much slower than the others; plenty of
        # draws so that every worker runs out.
        weights = np.ones(n_workers)
        if trial % 2:
            weights[rng.integers(n_workers)] = 0.1
        order = rng.choice(n_workers, size=4 * (n_items + n_workers) * n_workers * 10,
                           p=weights / weights.sum())
        order = np.concatenate([order, np.repeat(np.arange(n_workers), n_items + n_workers)])
        taker, taken_at, duplicates, visit = _draws_in_order(order, n_workers, n_items)
        assert duplicates == 0
        assert np.all(taker >= 0), "an item was never handed out"
        assert np.all(visit == n_workers), "a worker did not see every share exhausted"
        for share in range(n_workers):
            first = share * n_items // n_workers
            stop = (share + 1) * n_items // n_workers
            own = taker[first:stop] == share
            # The owner's items are a run from the share's front, taken front to back; the
            # others took the rest from the back, back to front.
            n_own = int(own.sum())
            assert np.all(own[:n_own]) and not np.any(own[n_own:])
            assert np.all(np.diff(taken_at[first:first + n_own]) > 0)
            assert np.all(np.diff(taken_at[first + n_own:stop]) < 0)


def test_with_equal_speeds_the_workers_keep_their_own_shares():
    n_workers, n_items = 2, 40
    order = np.tile(np.arange(n_workers), n_items)  # strict turns: each as fast as the other
    taker, _, _, _ = _draws_in_order(order, n_workers, n_items)
    assert taker.tolist() == [0] * 20 + [1] * 20


def test_a_slowed_worker_leaves_its_share_to_the_others():
    n_workers, n_items = 2, 40
    # Worker 1 draws once for every nine draws of worker 0.
    order = np.tile(np.array([0] * 9 + [1]), n_items)
    taker, _, _, _ = _draws_in_order(order, n_workers, n_items)
    assert np.count_nonzero(taker == 1) < 8
    assert np.all(taker[:20] == 0)


@njit(parallel=True)
def _parallel_counts(n_workers, n_items, rounds):
    counters = np.zeros(n_workers * COUNTER_STRIDE, dtype=np.int64)
    count = np.zeros(n_items, dtype=np.int64)
    for _ in range(rounds):
        reset_shares(counters, 0, n_workers)
        for worker in prange(n_workers):
            visit = 0
            while True:
                item, visit = take_item(counters, 0, worker, visit, n_workers, n_items)
                if item < 0:
                    break
                # a little uneven work, so that the threads run out at different times
                s = 0.0
                for j in range(50 * (item % 5)):
                    s += np.sqrt(j + 1.0)
                count[item] += 1 + int(s < 0.0)
    return count


@pytest.mark.parametrize("n_workers", [1, 2, 3, 8])
def test_parallel_workers_take_every_item_once(n_workers):
    # More workers than threads is fine too: a worker that runs late finds its share taken.
    rounds = 200
    for n_items in (0, 1, 5, 257):
        count = _parallel_counts(n_workers, n_items, rounds)
        assert np.all(count == rounds), (n_workers, n_items, numba.get_num_threads())


@njit(parallel=True)
def _hammer(counter, n_workers, adds, seen):
    for worker in prange(n_workers):
        for k in range(adds):
            seen[worker * adds + k] = fetch_add(counter, 0, 1)


def test_fetch_add_hands_out_each_value_once_when_threads_race():
    # Every worker adds to the same counter at once and keeps the values it got: they must be
    # 0, 1, 2, ... each once (a plain load-add-store, run this way, gave duplicates).
    workers, adds = 2 * numba.get_num_threads(), 100_000
    counter = np.zeros(1, dtype=np.int64)
    seen = np.full(workers * adds, -1, dtype=np.int64)
    _hammer(counter, workers, adds, seen)
    assert counter[0] == workers * adds
    np.testing.assert_array_equal(np.sort(seen), np.arange(workers * adds))
