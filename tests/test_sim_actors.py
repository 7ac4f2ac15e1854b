"""The simulator pool's Ray transport over a stand-in `ray` module: how the actors are declared, an actor
that does not start, an answer that does not come (its first line kept), and actors stopped even when
Ray is gone. The actors themselves are the real SimulatorActor, run in this process. A real local Ray
is in tests/test_sim_pool.py."""

from __future__ import annotations

import os
import re
import sys

import numpy as np
import pytest
from conftest import make_state

from planner.models import sim_actors
from planner.models.sim_actors import RaySimulatorPool, SimulatorActor
from planner.models.sim_pool import CHUNK_TIMEOUT_S, SimulatorPoolError, WorkerLost
from planner.models.simulator import SimulatorModel
from planner.tasks import Task

TASK = Task("rod-in-box")


class RayError(Exception):
    pass


class Ref:
    def __init__(self, call) -> None:
        self.call = call


class Handle:
    """An actor handle: each method's .remote(...) gives a ref that ray.get runs."""

    def __init__(self, ray, actor) -> None:
        self.ray, self.actor = ray, actor

    def __getattr__(self, name):
        method = getattr(self.actor, name)
        return type("Method", (), {"remote": staticmethod(lambda *a: Ref(lambda: method(*a)))})


class FakeRay:
    """The part of Ray the pool uses. `fail` holds errors ray.get raises, in turn, instead of answering."""

    def __init__(self) -> None:
        self.declared: list[dict] = []
        self.started: list[Handle] = []
        self.killed: list[Handle] = []
        self.timeouts: list[float] = []
        self.fail: list[BaseException] = []
        self.exceptions = type("exceptions", (), {"RayError": RayError})

    def remote(self, **options):
        self.declared.append(options)
        ray = self

        def decorate(cls):
            class ActorClass:
                @staticmethod
                def remote(*args):
                    h = Handle(ray, cls(*args))
                    ray.started.append(h)
                    return h

            return ActorClass

        return decorate

    def get(self, ref: Ref, timeout: float):
        self.timeouts.append(timeout)
        if self.fail:
            raise self.fail.pop(0)
        return ref.call()

    def kill(self, handle: Handle) -> None:
        self.killed.append(handle)
        handle.actor.model.close()


@pytest.fixture
def ray(monkeypatch):
    fake = FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    sim_actors._actor_class.cache_clear()  # the actor class is made once per process, from the ray it finds
    yield fake
    sim_actors._actor_class.cache_clear()
    for h in fake.started:
        h.actor.model.close()


def batch(n: int) -> tuple[np.ndarray, np.ndarray]:
    states = np.stack([make_state().vec] * n)
    params = np.array([[0.30 + 0.02 * i, -0.25, 0.10, 0.2] for i in range(n)])
    return states, params


def in_process(states: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, list[bool]]:
    """The Picks' predictions and terminations of the simulator model in this process."""
    local = SimulatorModel(TASK)
    try:
        return local.predict_batch("pick", states, params), local.last_terminated
    finally:
        local.close()


def test_actors_ask_for_no_cpu_are_not_restarted_by_ray_and_answer_as_the_model_in_process(ray):
    pool = RaySimulatorPool(TASK, 2)
    assert ray.declared == [{"num_cpus": 0, "max_restarts": 0}]  # one actor class for every actor
    assert len(ray.started) == 2 and all(isinstance(h.actor, SimulatorActor) for h in ray.started)
    assert all(h.actor.model.task == TASK for h in ray.started)
    states, params = batch(3)
    want, terminated = in_process(states, params)
    np.testing.assert_array_equal(pool.predict_batch("pick", states, params), want)
    assert pool.last_terminated == terminated
    assert set(ray.timeouts) == {CHUNK_TIMEOUT_S}  # readiness and every answer
    pool.close()
    assert ray.killed == ray.started


def test_an_actor_answers_ready_and_its_process_id():
    actor = SimulatorActor("rod-in-box")
    try:
        assert actor.ready() == "ready" and actor.pid() == os.getpid()
    finally:
        actor.model.close()


@pytest.mark.parametrize("error", [RayError("no node"), TimeoutError()])
def test_an_actor_that_does_not_start_is_killed_and_named(ray, error):
    ray.fail = [error]
    with pytest.raises(SimulatorPoolError, match=r"^a simulator actor for rod-in-box did not start on the Ray "
                                                 r"cluster; rerun with --sim-workers 1 to predict in each job$"):
        RaySimulatorPool(TASK, 2)
    assert ray.killed == ray.started[:1]


@pytest.mark.parametrize("error, reason", [
    (RayError("The actor died unexpectedly.\nmore lines of Ray's log"), "The actor died unexpectedly."),
    (RayError(), "RayError"), (TimeoutError(), "TimeoutError")])
def test_an_answer_that_does_not_come_is_a_lost_worker_named_by_its_first_line(ray, error, reason):
    pool = RaySimulatorPool(TASK, 2)
    victim = pool.workers[0]
    states, params = batch(2)
    ref = pool._submit(victim, "pick", states, params)
    ray.fail = [error]
    with pytest.raises(WorkerLost, match=f"^{re.escape(reason)}$"):
        pool._answer(victim, ref)
    pool.close()


def test_a_lost_actor_is_killed_and_replaced_and_its_chunk_sent_again(ray):
    pool = RaySimulatorPool(TASK, 2)
    first = list(pool.workers)
    states, params = batch(2)
    ray.fail = [RayError("The actor died unexpectedly.")]  # worker 0's answer
    got = pool.predict_batch("pick", states, params)
    assert pool.workers[0] is not first[0] and pool.workers[1] is first[1]
    assert ray.killed == [first[0]] and len(ray.started) == 3
    np.testing.assert_array_equal(got, in_process(states, params)[0])
    pool.close()


def test_actors_are_stopped_quietly_when_ray_is_already_gone(ray):
    pool = RaySimulatorPool(TASK, 2)

    def gone(handle):
        handle.actor.model.close()
        raise RuntimeError("Ray has not been started yet")

    ray.kill = gone
    pool.close()
    assert pool.workers == []
