"""The process's warm simulator pools over stand-in pools: one per task, worker count and backend, a
closed one started again, and every pool closed when the process ends. Real pools are in
tests/test_sim_pool.py."""

from __future__ import annotations

import pytest

from planner.models import sim_pools
from planner.tasks import Task

BOX, DRAWER = Task("rod-in-box"), Task("rod-in-drawer")


class StandInPool:
    def __init__(self, task, workers) -> None:
        self.task, self.workers, self.closed = task, [object() for _ in range(workers)], False

    def close(self) -> None:
        self.closed, self.workers = True, []


class StandInRayPool(StandInPool):
    pass


@pytest.fixture
def pools(monkeypatch):
    monkeypatch.setattr(sim_pools, "SimulatorPool", StandInPool)
    monkeypatch.setattr(sim_pools, "RaySimulatorPool", StandInRayPool)
    monkeypatch.setattr(sim_pools, "_POOLS", {})
    return sim_pools._POOLS


def test_one_pool_per_task_worker_count_and_backend_kept_for_later_plans(pools):
    a = sim_pools.simulator_pool(BOX, 2)
    assert type(a) is StandInPool and a.task is BOX and len(a.workers) == 2
    assert sim_pools.simulator_pool(BOX, 2) is a and sim_pools.simulator_pool(BOX, 2, "process") is a
    others = [sim_pools.simulator_pool(DRAWER, 2), sim_pools.simulator_pool(BOX, 3),
              sim_pools.simulator_pool(BOX, 2, "ray")]
    assert len({id(p) for p in [a, *others]}) == 4 and type(others[2]) is StandInRayPool
    assert set(pools) == {("rod-in-box", 2, "process"), ("rod-in-drawer", 2, "process"), ("rod-in-box", 3, "process"),
                          ("rod-in-box", 2, "ray")}


def test_a_closed_pool_is_started_again(pools):
    a = sim_pools.simulator_pool(BOX, 2)
    a.close()
    b = sim_pools.simulator_pool(BOX, 2)
    assert b is not a and len(b.workers) == 2 and pools[("rod-in-box", 2, "process")] is b


def test_every_pool_is_closed_when_the_process_ends(pools):
    made = [sim_pools.simulator_pool(BOX, 2), sim_pools.simulator_pool(DRAWER, 2, "ray")]
    sim_pools._close_pools()
    assert all(p.closed for p in made) and pools == {}
