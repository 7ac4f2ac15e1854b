"""The simulator pool: the same predictions as the in-process simulator model, bit for bit, after any
history; a worker killed mid-batch is replaced and the batch completes."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np
import pytest

from planner.models.sim_pool import SimulatorPool, simulator_pool
from planner.models.simulator import SimulatorModel
from planner.planning import ModelPool
from planner.skills import generate
from planner.tasks import Task
from planner.world.world import PybulletWorld


def batch(task: Task, seed: int, skill: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    with PybulletWorld(record=False) as w:
        s = w.reset(task, seed)
    params = np.array(generate(task, skill, s, np.random.default_rng(seed), n=n))
    return np.repeat(s.vec[None], len(params), 0), params


@pytest.fixture(scope="module")
def box_pool():
    pool = SimulatorPool(Task("rod-in-box"), 2)
    yield pool
    pool.close()


@pytest.mark.parametrize("task_name, skill", [("rod-in-box", "pick"), ("rod-in-drawer", "open-drawer")])
def test_pool_and_in_process_predictions_are_identical(box_pool, task_name, skill):
    task = Task(task_name)
    pool = box_pool if task_name == "rod-in-box" else SimulatorPool(task, 2)
    states, params = batch(task, 3, skill, 5)
    local = SimulatorModel(task)
    want = local.predict_batch(skill, states, params)
    pool.predict_batch(skill, states[::-1], params[::-1])  # history in every worker first
    got = pool.predict_batch(skill, states, params)
    np.testing.assert_array_equal(got, want)
    assert pool.last_terminated == local.last_terminated and len(got) == len(params) >= 3
    one = pool.predict_batch(skill, states[:1], params[:1])  # fewer rows than workers
    np.testing.assert_array_equal(one, want[:1])
    local.close()
    if pool is not box_pool:
        pool.close()


def test_a_worker_killed_mid_batch_is_replaced_and_the_batch_completes(box_pool):
    task = Task("rod-in-box")
    states, params = batch(task, 5, "pick", 5)
    states, params = np.tile(states, (4, 1)), np.tile(params, (4, 1))  # long chunks: the kill lands inside one
    want = SimulatorModel(task).predict_batch("pick", states, params)
    victim = box_pool.workers[1].proc.pid
    threading.Timer(0.1, lambda: os.kill(victim, signal.SIGKILL)).start()  # while it predicts
    got = box_pool.predict_batch("pick", states, params)
    np.testing.assert_array_equal(got, want)
    assert box_pool.workers[1].proc.pid != victim and box_pool.workers[1].proc.is_alive()


def test_model_pools_share_one_warm_simulator_pool_per_process():
    task = Task("rod-in-drawer")
    with ModelPool(task, sim_workers=2) as a:
        first = a.get("simulator")
        pids = [w.proc.pid for w in first.workers]
    with ModelPool(task, sim_workers=2) as b:  # a later job: the same processes, still running
        assert b.get("simulator") is first and [w.proc.pid for w in first.workers] == pids
    assert simulator_pool(task, 2) is first and all(w.proc.is_alive() for w in first.workers)
    assert isinstance(ModelPool(task).get("simulator"), SimulatorModel)  # default: in-process
    first.close()


def test_a_worker_that_cannot_start_is_one_line_not_a_hang():
    from types import SimpleNamespace

    from planner.models.sim_pool import SimulatorPoolError

    with pytest.raises(SimulatorPoolError, match="did not start") as e:
        SimulatorPool(SimpleNamespace(name="no-such-task"), 2)  # the worker's Task() raises at start
    assert "\n" not in str(e.value) and "--sim-workers 1" in str(e.value)
