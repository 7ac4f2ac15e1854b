"""The simulator pool's batching (planner.models.sim_pool.ChunkedPool) over a stand-in transport: one
contiguous chunk per worker, answers put back in order, a lost worker replaced and its chunk sent
again once, and a second loss one line."""

from __future__ import annotations

import numpy as np
import pytest

from planner.models.sim_pool import ChunkedPool, SimulatorPoolError, WorkerLost
from planner.tasks import Task


class Worker:
    def __init__(self, number: int) -> None:
        self.number = number
        self.chunks: list[list[float]] = []
        self.stopped: bool | None = None  # None: running; else whether it was killed


class ScriptedPool(ChunkedPool):
    """Workers that answer state * 10 (terminated where the state's first entry is even), except that
    worker slots listed in `lose` lose their answer, once per listing."""

    def __init__(self, workers: int, lose: list[int] | None = None) -> None:
        self.started: list[Worker] = []
        self.lose = list(lose or [])
        super().__init__(Task("rod-in-box"), workers)

    def _start(self) -> Worker:
        w = Worker(len(self.started))
        self.started.append(w)
        return w

    def _submit(self, worker, skill, states, params):
        worker.chunks.append(states[:, 0].tolist())
        return (skill, states.copy(), params.copy())

    def _answer(self, worker, handle):
        slot = self.workers.index(worker)
        if slot in self.lose:
            self.lose.remove(slot)
            raise WorkerLost("gone")
        _, states, _ = handle
        return states * 10, [int(s[0]) % 2 == 0 for s in states]

    def _stop(self, worker, *, kill: bool) -> None:
        worker.stopped = kill


def batch(n: int) -> tuple[np.ndarray, np.ndarray]:
    states = np.repeat(np.arange(n, dtype=np.float64)[:, None], 3, axis=1)
    return states, np.zeros((n, 4))


def test_a_pool_needs_two_workers():
    with pytest.raises(ValueError, match="at least 2 workers; use SimulatorModel in-process"):
        ScriptedPool(1)


def test_each_worker_gets_one_contiguous_chunk_and_the_answers_come_back_in_order():
    pool = ScriptedPool(3)
    states, params = batch(7)
    out = pool.predict_batch("pick", states, params)
    np.testing.assert_array_equal(out, states * 10)
    assert [w.chunks for w in pool.started] == [[[0, 1, 2]], [[3, 4]], [[5, 6]]]  # numpy's array_split
    assert pool.last_terminated == [True, False, True, False, True, False, True]


def test_fewer_predictions_than_workers_leave_the_rest_idle():
    pool = ScriptedPool(4)
    states, params = batch(2)
    np.testing.assert_array_equal(pool.predict_batch("pick", states[0], params[0]), states[:1] * 10)  # one state
    assert [w.chunks for w in pool.started] == [[[0]], [], [], []]
    np.testing.assert_array_equal(pool.predict_batch("pick", states, params), states * 10)
    assert [w.chunks for w in pool.started] == [[[0], [0]], [[1]], [], []]


def test_a_lost_worker_is_replaced_and_only_its_chunk_sent_again():
    pool = ScriptedPool(3, lose=[1])
    states, params = batch(6)
    np.testing.assert_array_equal(pool.predict_batch("lift-and-drop", states, params), states * 10)
    lost, replacement = pool.started[1], pool.started[3]
    assert lost.stopped is True and pool.workers[1] is replacement  # killed, and a new one in its slot
    assert replacement.chunks == [[2, 3]] and pool.started[0].chunks == [[0, 1]] and pool.started[2].chunks == [[4, 5]]
    assert pool.last_terminated == [True, False, True, False, True, False]


def test_a_worker_lost_twice_on_one_batch_is_one_line():
    pool = ScriptedPool(2, lose=[0, 0])
    states, params = batch(4)
    with pytest.raises(SimulatorPoolError, match=r"^simulator worker 0 failed twice on a batch of pick predictions; "
                                                 r"rerun with --sim-workers 1 to predict in-process$"):
        pool.predict_batch("pick", states, params)
    assert len(pool.started) == 3  # replaced once, not again


def test_two_workers_lost_at_once_are_both_replaced():
    pool = ScriptedPool(3, lose=[0, 2])
    states, params = batch(3)
    np.testing.assert_array_equal(pool.predict_batch("pick", states, params), states * 10)
    assert [w.number for w in pool.workers] == [3, 1, 4]


def test_closing_stops_every_worker_gently():
    pool = ScriptedPool(2)
    first = list(pool.workers)
    pool.close()
    assert [w.stopped for w in first] == [False, False] and pool.workers == []
