"""The simulator model spread over warm workers: one batch of predictions (the parameter candidates
of one expansion) split into contiguous chunks, one per worker, run at once.

Every prediction builds its scene anew in its worker's client (SimulatorModel.fresh_scene), so it
does not depend on what the worker predicted before, and the pool gives the in-process predictions
bit for bit: a plan is the same with any number of workers. Workers are started once per process and task
(planner.models.sim_pools) and kept for every later plan; a worker that dies is replaced and its chunk sent
again, once. Workers are local processes, or Ray actors (planner.models.sim_actors) when the jobs
themselves run on Ray.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from multiprocessing.connection import Connection

import numpy as np

from planner.errors import UserError
from planner.tasks import Task

# how long a chunk may take before its worker counts as hung: a prediction takes 0.1-0.2 s
CHUNK_TIMEOUT_S = 600.0


class SimulatorPoolError(UserError):
    """A simulator worker failed twice on the same chunk."""


def predict_chunk(model, skill: str, states: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, list[bool]]:
    """What a worker answers for one chunk: its predictions and which rollouts terminated."""
    out = model.predict_batch(skill, states, params)
    return out, list(model.last_terminated)


def _serve(conn: Connection, task_name: str) -> None:
    """A worker: one warm SimulatorModel, predicting the chunks it is sent until told to stop. A
    terminal's Ctrl-C reaches it too; the process that owns the pool decides what stops (it stops the
    worker, or ends and takes its daemonic workers with it), so the worker ignores the signal, and a
    pipe closed from the other end (that process killed) ends it quietly."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from planner.models.simulator import SimulatorModel

    model = SimulatorModel(Task(task_name))
    try:
        conn.send("ready")
        while (msg := conn.recv()) is not None:
            conn.send(predict_chunk(model, *msg))
    except (EOFError, OSError):
        pass
    finally:
        model.close()


class WorkerLost(Exception):
    """A worker's answer did not come: it died, hung past CHUNK_TIMEOUT_S or could not be reached."""


class ChunkedPool:
    """The simulator model (name "simulator") with each batch split over warm workers; the transport
    (local processes here, Ray actors in planner.models.sim_actors) is the subclass's."""

    name = "simulator"

    def __init__(self, task: Task, workers: int) -> None:
        if workers < 2:
            raise ValueError("a simulator pool needs at least 2 workers; use SimulatorModel in-process")
        self.task = task
        self.workers = [self._start() for _ in range(workers)]
        self.last_terminated: list[bool] = []

    # the transport: start a worker, send it a chunk, wait for its answer, stop it
    def _start(self):
        raise NotImplementedError

    def _submit(self, worker, skill: str, states: np.ndarray, params: np.ndarray):
        raise NotImplementedError

    def _answer(self, worker, handle) -> tuple[np.ndarray, list[bool]]:
        """The chunk's predictions and terminations, or WorkerLost."""
        raise NotImplementedError

    def _stop(self, worker, *, kill: bool) -> None:
        raise NotImplementedError

    def _replace(self, i: int) -> None:
        self._stop(self.workers[i], kill=True)
        self.workers[i] = self._start()

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        chunks = [c for c in np.array_split(np.arange(len(states)), len(self.workers)) if len(c)]
        results: dict[int, tuple[np.ndarray, list[bool]]] = {}
        pending = list(range(len(chunks)))
        for attempt in range(2):
            handles = {i: self._submit(self.workers[i], skill, states[chunks[i]], params[chunks[i]]) for i in pending}
            failed = []
            for i in pending:
                try:
                    results[i] = self._answer(self.workers[i], handles[i])
                except WorkerLost:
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
            self._stop(w, kill=False)
        self.workers = []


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


class SimulatorPool(ChunkedPool):
    """The pool's workers as local processes (spawned: no inherited pybullet clients)."""

    def __init__(self, task: Task, workers: int) -> None:
        self._ctx = mp.get_context("spawn")
        super().__init__(task, workers)

    def _start(self) -> _Worker:
        return _Worker(self._ctx, self.task.name)

    def _submit(self, worker: _Worker, skill: str, states: np.ndarray, params: np.ndarray) -> None:
        try:
            worker.conn.send((skill, states, params))
        except (OSError, EOFError):
            pass  # a dead worker: noticed when its answer does not come

    def _answer(self, worker: _Worker, handle: None) -> tuple[np.ndarray, list[bool]]:
        try:
            if not worker.conn.poll(CHUNK_TIMEOUT_S):
                raise WorkerLost("timed out")
            return worker.conn.recv()
        except (OSError, EOFError) as e:
            raise WorkerLost(str(e)) from None

    def _stop(self, worker: _Worker, *, kill: bool) -> None:
        if not kill:
            try:
                worker.conn.send(None)
            except (OSError, EOFError):
                pass
            worker.proc.join(timeout=5)
        if worker.proc.is_alive():
            worker.proc.kill()
        worker.proc.join(timeout=5)
        worker.conn.close()
