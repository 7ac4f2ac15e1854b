"""The simulator model spread over warm processes: one batch of predictions (the parameter candidates
of one expansion) split into contiguous chunks, one per worker, run at once.

Every prediction starts from the same clean reset of its client (SimulatorModel._clean_reset), so a
prediction does not depend on the ones its process made before: the pool gives the in-process model's
predictions bit for bit (tests/test_sim_pool.py). Workers are started once per process and task
(`simulator_pool`) and kept for every later plan; a worker that dies is replaced and its chunk sent
again, once.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
from multiprocessing.connection import Connection

import numpy as np

from planner.errors import UserError
from planner.tasks import Task

# how long a chunk may take before its worker counts as hung: a prediction takes 0.1-0.2 s
CHUNK_TIMEOUT_S = 600.0


class SimulatorPoolError(UserError):
    """A simulator worker failed twice on the same chunk."""


def _serve(conn: Connection, task_name: str) -> None:
    """A worker: one warm SimulatorModel, predicting the chunks it is sent until told to stop."""
    from planner.models.simulator import SimulatorModel

    model = SimulatorModel(Task(task_name))
    conn.send("ready")
    while True:
        msg = conn.recv()
        if msg is None:
            break
        skill, states, params = msg
        out = model.predict_batch(skill, states, params)
        conn.send((out, list(model.last_terminated)))
    model.close()


class _Worker:
    def __init__(self, ctx, task_name: str) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, task_name), daemon=True)
        self.proc.start()
        child.close()
        try:
            ready = self.conn.poll(CHUNK_TIMEOUT_S) and self.conn.recv() == "ready"
        except (OSError, EOFError):
            ready = False
        if not ready:
            self.proc.kill()
            self.proc.join(timeout=5)
            raise SimulatorPoolError(f"a simulator worker for {task_name} did not start (exit code "
                                     f"{self.proc.exitcode}); rerun with --sim-workers 1 to predict in-process")

    def close(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, EOFError):
            pass
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
        self.conn.close()


class SimulatorPool:
    """The simulator model (name "simulator") with its predictions spread over `workers` processes."""

    name = "simulator"

    def __init__(self, task: Task, workers: int) -> None:
        if workers < 2:
            raise ValueError("a simulator pool needs at least 2 workers; use SimulatorModel in-process")
        self.task = task
        self._ctx = mp.get_context("spawn")  # clean workers: no inherited pybullet clients
        self.workers = [_Worker(self._ctx, task.name) for _ in range(workers)]
        self.last_terminated: list[bool] = []

    def _replace(self, i: int) -> None:
        old = self.workers[i]
        if old.proc.is_alive():
            old.proc.kill()
        old.proc.join(timeout=5)
        old.conn.close()
        self.workers[i] = _Worker(self._ctx, self.task.name)

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        chunks = [c for c in np.array_split(np.arange(len(states)), len(self.workers)) if len(c)]
        results: dict[int, tuple[np.ndarray, list[bool]]] = {}
        pending = list(range(len(chunks)))
        for attempt in range(2):
            for i in pending:
                try:
                    self.workers[i].conn.send((skill, states[chunks[i]], params[chunks[i]]))
                except (OSError, EOFError):
                    pass  # a dead worker: noticed below, when its answer does not come
            failed = []
            for i in pending:
                w = self.workers[i]
                try:
                    if not w.conn.poll(CHUNK_TIMEOUT_S):
                        raise EOFError("timed out")
                    results[i] = w.conn.recv()
                except (OSError, EOFError):
                    failed.append(i)
            if not failed:
                break
            if attempt == 1:
                raise SimulatorPoolError(f"simulator worker {failed[0]} failed twice on a batch of {skill} "
                                         f"predictions; rerun with --sim-workers 1 to predict in-process")
            for i in failed:
                self._replace(i)
            pending = failed
        out = np.concatenate([results[i][0] for i in range(len(chunks))])
        self.last_terminated = [t for i in range(len(chunks)) for t in results[i][1]]
        return out

    def close(self) -> None:
        for w in self.workers:
            w.close()
        self.workers = []


_POOLS: dict[tuple[str, int], SimulatorPool] = {}


def simulator_pool(task: Task, workers: int) -> SimulatorPool:
    """The process's pool for a task and worker count, started on first use and kept for later plans."""
    key = (task.name, workers)
    pool = _POOLS.get(key)
    if pool is None or not pool.workers:
        pool = _POOLS[key] = SimulatorPool(task, workers)
    return pool


@atexit.register
def _close_pools() -> None:
    for pool in _POOLS.values():
        pool.close()
    _POOLS.clear()
