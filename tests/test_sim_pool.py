"""The simulator pool: the same predictions as the in-process simulator model, bit for bit, after any
history; a simulator prediction does not depend on the ones before it; a worker killed mid-batch is
replaced and the batch completes."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from planner.models.sim_pool import SimulatorPool
from planner.models.sim_pools import simulator_pool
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
        workers = list(pool.workers)
        pool.close()
        assert [w.proc.exitcode for w in workers] == [0, 0]  # told to stop, each closed its model and ended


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


def test_a_ctrl_c_to_a_worker_leaves_it_predicting(box_pool):
    # a terminal's Ctrl-C reaches every worker: the process owning the pool decides what stops
    task = Task("rod-in-box")
    states, params = batch(task, 5, "pick", 5)
    states, params = np.tile(states, (4, 1)), np.tile(params, (4, 1))
    want = SimulatorModel(task).predict_batch("pick", states, params)
    worker = box_pool.workers[1].proc.pid
    threading.Timer(0.1, lambda: os.kill(worker, signal.SIGINT)).start()  # while it predicts
    np.testing.assert_array_equal(box_pool.predict_batch("pick", states, params), want)
    assert box_pool.workers[1].proc.pid == worker and box_pool.workers[1].proc.is_alive()  # not replaced


def test_a_worker_whose_owner_is_gone_ends_quietly():
    import multiprocessing as mp

    from planner.models.sim_pool import _serve

    ours, theirs = mp.Pipe()
    owner = threading.Thread(target=lambda: (ours.recv(), ours.close()))  # reads "ready", then is gone
    owner.start()
    before = signal.getsignal(signal.SIGINT)
    try:
        _serve(theirs, "rod-in-box")  # returns instead of raising EOFError
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
    owner.join()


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


# --------------------------------------------------------------------------- Ray actors


@pytest.fixture(scope="module")
def local_ray():
    import ray  # the test extra installs it: a missing Ray fails here, loudly

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_actors_give_the_in_process_predictions_and_replace_a_killed_actor(local_ray):
    from planner.models.sim_actors import RaySimulatorPool

    task = Task("rod-in-box")
    states, params = batch(task, 5, "pick", 5)
    local = SimulatorModel(task)
    want = local.predict_batch("pick", states, params)
    pool = RaySimulatorPool(task, 2)
    try:
        pool.predict_batch("pick", states[::-1], params[::-1])  # history in every actor first
        np.testing.assert_array_equal(pool.predict_batch("pick", states, params), want)
        assert pool.last_terminated == local.last_terminated
        # an actor process killed while it predicts: replaced, and the batch still completes
        long_s, long_p = np.tile(states, (4, 1)), np.tile(params, (4, 1))
        victim = local_ray.get(pool.workers[1].pid.remote())
        threading.Timer(0.5, lambda: os.kill(victim, signal.SIGKILL)).start()
        got = pool.predict_batch("pick", long_s, long_p)
        np.testing.assert_array_equal(got, np.tile(want, (4, 1)))
        assert local_ray.get(pool.workers[1].pid.remote()) != victim
    finally:
        pool.close()
        local.close()


def test_simulator_pool_picks_its_backend(local_ray):
    from planner.models.sim_actors import RaySimulatorPool

    task = Task("rod-in-box")
    with ModelPool(task, sim_workers=2, sim_backend="ray") as pool:
        ray_pool = pool.get("simulator")
    assert isinstance(ray_pool, RaySimulatorPool) and simulator_pool(task, 2, "ray") is ray_pool
    assert isinstance(simulator_pool(task, 2), SimulatorPool) and simulator_pool(task, 2) is not ray_pool
    ray_pool.close()
    simulator_pool(task, 2).close()


def test_sim_workers_bounds_follow_the_executor(monkeypatch):
    from pipeline.executors import check_sim_workers, ray_jobs_in_flight, sim_backend
    from planner.errors import UserError

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    check_sim_workers("local", 1, 2)
    with pytest.raises(UserError, match="--workers 2 x --sim-workers 2 = 4 busy processes on 2 cores"):
        check_sim_workers("local", 2, 2)
    check_sim_workers("ray", 2, 4)  # the cluster's CPUs bound the jobs in flight instead
    check_sim_workers("local", None, 2)  # one plan (pipe plan) may take every core
    with pytest.raises(UserError, match=r"^--sim-workers 3: more busy processes than the 2 cores; keep it at most 2$"):
        check_sim_workers("local", None, 3)
    from pipeline.collect.runner import CollectRequest
    with pytest.raises(UserError, match=r"^--sim-workers: Input should be greater than or equal to 1 \(got 0\)$"):
        CollectRequest(run_dir=Path("/nonexistent/run"), task="rod-in-box", episodes=1, executor="ray", sim_workers=0)
    assert sim_backend("ray") == "ray" and sim_backend("local") == "process"
    # without actors every job is submitted (Ray's CPU accounting bounds them); with them CPUs // S
    assert ray_jobs_in_flight(8, 100, 1) == 100
    assert ray_jobs_in_flight(8, 100, 2) == 4 and ray_jobs_in_flight(8.0, 100, 3) == 2
    assert ray_jobs_in_flight(2, 100, 4) == 1 and ray_jobs_in_flight(8, 3, 2) == 3


# A start state and Pick parameters met while planning a RodInDrawer episode (small recipe, collection
# seed 0, episode 1): the rod lands near the drawer's edge, where the outcome is chaotic.
HISTORY_STATE = np.array([0.40881161544128175, 0.06214672468526078, 0.18, -0.0294413832988889, 0.3263473681544822,
                          0.0645752879275033, 0.0265, 1.5413549434960077, 0.4870888391340132, -0.2957003978327214,
                          0.008441395164383435, -1.1136479752400839, 0.07, 0.40761967709456093,
                          -0.052619874754530144, 0.04812163758501286])
HISTORY_PARAMS = np.array([0.40881161544128175, 0.062146724685260786, 0.0265, -0.0294413832988889])


def test_a_simulator_prediction_does_not_depend_on_the_predictions_before():
    # a warm model that restored a saved state into its used scene predicted z = 0.011 m for this
    # rod, then 0.025 m, then 0.011 m again; every prediction now equals a new model's first one
    task = Task("rod-in-drawer")
    model = SimulatorModel(task)
    other_states, other_params = batch(task, 3, "pick", 3)
    try:
        first = model.predict_batch("pick", HISTORY_STATE[None], HISTORY_PARAMS[None])[0]
        again = model.predict_batch("pick", HISTORY_STATE[None], HISTORY_PARAMS[None])[0]
        model.predict_batch("pick", other_states, other_params)  # other rollouts between
        after_others = model.predict_batch("pick", HISTORY_STATE[None], HISTORY_PARAMS[None])[0]
    finally:
        model.close()
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(after_others, first)
