"""The warm simulator pools of this process: one per task, worker count and backend, started on first
use and kept for every later plan (a job's ModelPool asks here; planner.planning)."""

from __future__ import annotations

import atexit

from planner.models.sim_actors import RaySimulatorPool  # imports Ray only when an actor starts
from planner.models.sim_pool import ChunkedPool, SimulatorPool
from planner.tasks import Task

_POOLS: dict[tuple[str, int, str], ChunkedPool] = {}


def simulator_pool(task: Task, workers: int, backend: str = "process") -> ChunkedPool:
    """The process's pool for a task, worker count and backend ("ray": Ray actors, when the jobs run on
    Ray; else local processes), started on first use and kept for later plans."""
    key = (task.name, workers, backend)
    pool = _POOLS.get(key)
    if pool is None or not pool.workers:
        pool = _POOLS[key] = (RaySimulatorPool if backend == "ray" else SimulatorPool)(task, workers)
    return pool


@atexit.register
def _close_pools() -> None:
    for pool in _POOLS.values():
        pool.close()
    _POOLS.clear()
