"""The simulator pool's workers as Ray actors, for jobs that themselves run on Ray (`--executor ray`).

Each actor holds one warm SimulatorModel, like a local worker process, and answers the same chunks
with the same predictions (tests/test_sim_pool.py). Actors ask Ray for no CPU: the driver keeps at
most (cluster CPUs // sim workers) jobs in flight (pipeline.executors), so the jobs' actors fit the
cluster, and a job blocked on its actors never waits for a CPU that another job's idle actors hold.
An actor that dies (its node lost, the process killed) is replaced and its chunk sent again, once.
"""

from __future__ import annotations

import functools

import numpy as np

from planner.models.sim_pool import CHUNK_TIMEOUT_S, ChunkedPool, SimulatorPoolError, WorkerLost, predict_chunk
from planner.tasks import Task


class SimulatorActor:
    """One warm simulator model in a Ray actor process."""

    def __init__(self, task_name: str) -> None:
        from planner.models.simulator import SimulatorModel

        self.model = SimulatorModel(Task(task_name))

    def ready(self) -> str:
        return "ready"

    def pid(self) -> int:
        import os

        return os.getpid()

    def predict(self, skill: str, states: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, list[bool]]:
        return predict_chunk(self.model, skill, states, params)


@functools.cache
def _actor_class():
    import ray

    return ray.remote(num_cpus=0, max_restarts=0)(SimulatorActor)


class RaySimulatorPool(ChunkedPool):
    """The simulator model with each batch split over Ray actors."""

    def _start(self):
        import ray

        actor = _actor_class().remote(self.task.name)
        try:
            ray.get(actor.ready.remote(), timeout=CHUNK_TIMEOUT_S)
        except (ray.exceptions.RayError, TimeoutError):
            ray.kill(actor)
            raise SimulatorPoolError(f"a simulator actor for {self.task.name} did not start on the Ray cluster; "
                                     f"rerun with --sim-workers 1 to predict in each job") from None
        return actor

    def _submit(self, actor, skill: str, states: np.ndarray, params: np.ndarray):
        return actor.predict.remote(skill, states, params)

    def _answer(self, actor, ref) -> tuple[np.ndarray, list[bool]]:
        import ray

        try:
            return ray.get(ref, timeout=CHUNK_TIMEOUT_S)
        except (ray.exceptions.RayError, TimeoutError) as e:  # actor died, node lost, timed out
            raise WorkerLost(str(e).splitlines()[0] if str(e) else type(e).__name__) from None

    def _stop(self, actor, *, kill: bool) -> None:
        import ray

        try:
            ray.kill(actor)
        except Exception:  # Ray already shut down, or the actor already gone: nothing left to stop
            pass
