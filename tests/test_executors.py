"""How jobs run (pipeline.executors): every result handed over once with its spec's index, in order
when serial, a failed job's finished neighbours still handed over, and the checks of the options that
choose the executor, made before any job starts."""

from __future__ import annotations

import os
import socket

import pytest
from pool_jobs import finish_or_interrupt  # top-level in a light module: spawned workers import it

from pipeline import executors
from pipeline.executors import check_executor, check_sim_workers, run_jobs
from planner.errors import UserError


def test_no_specs_start_nothing(monkeypatch):
    def no_ray(*_):
        raise AssertionError("Ray started for no jobs")

    monkeypatch.setattr(executors, "_run_ray", no_ray)
    assert list(run_jobs(finish_or_interrupt, [], workers=2)) == []
    assert list(run_jobs(finish_or_interrupt, [], executor="ray")) == []


def test_one_worker_runs_the_jobs_here_in_order():
    seen = []

    def job(spec):
        seen.append(spec)
        return spec * 10

    assert list(run_jobs(job, [3, 1, 2])) == [(0, 30), (1, 10), (2, 20)]  # a local function: no pickling
    assert seen == [3, 1, 2]


def test_a_pool_hands_over_every_result_with_its_index():
    specs = [("a", 0.3), ("b", 0.0), ("c", 0.1), ("d", 0.0)]
    got = list(run_jobs(finish_or_interrupt, specs, workers=2))
    assert sorted(got) == [(0, "a"), (1, "b"), (2, "c"), (3, "d")]


def test_a_failed_job_still_hands_over_the_jobs_that_finished():
    # "interrupt" fails while "slow" runs: the failure reaches the caller after "slow" is handed over
    got = []
    with pytest.raises(KeyboardInterrupt):
        for i, name in run_jobs(finish_or_interrupt, [("slow", 1.0), ("interrupt", 0.1)], workers=2):
            got.append((i, name))
    assert got == [(0, "slow")]


def test_the_ray_executor_goes_to_ray_with_the_simulator_workers(monkeypatch):
    calls = []

    def fake_ray(fn, specs, address, sim_workers):
        calls.append((address, sim_workers))
        yield from ((i, fn(s)) for i, s in enumerate(specs))

    monkeypatch.setattr(executors, "_run_ray", fake_ray)
    assert list(run_jobs(str, [1, 2], workers=2, executor="ray", ray_address="h:1", sim_workers=3)) == \
        [(0, "1"), (1, "2")]
    assert calls == [("h:1", 3)]


def test_a_ray_address_needs_the_ray_executor():
    check_executor("local")
    check_executor("ray", "127.0.0.1:6379")
    check_executor("ray")
    with pytest.raises(UserError, match=r"^--ray-address 10\.0\.0\.2:6379 needs --executor ray; without it"):
        check_executor("local", "10.0.0.2:6379")


def test_a_local_pool_size_is_refused_with_the_ray_executor():
    check_executor("local", workers=2)
    check_executor("ray", workers=1)
    with pytest.raises(UserError, match=r"^--workers 2 sizes the local process pool; with --executor ray the "
                                        r"cluster's CPUs decide how many jobs run at once: leave --workers out$"):
        check_executor("ray", "127.0.0.1:6379", workers=2)


def test_simulator_workers_may_fill_the_cores_but_not_more(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    check_sim_workers("local", 2, 2)  # 4 busy processes on 4 cores
    check_sim_workers("local", 1, 4)
    check_sim_workers("local", 8, 1)  # no simulator workers: the jobs' own processes only
    with pytest.raises(UserError, match=r"--workers 1 x --sim-workers 5 = 5 busy processes on 4 cores.*"
                                        r"--workers 1 --sim-workers 4\)$"):
        check_sim_workers("local", 1, 5)
    monkeypatch.setattr(os, "cpu_count", lambda: None)  # unknown: one core
    with pytest.raises(UserError, match="on 1 cores"):
        check_sim_workers("local", 1, 2)


@pytest.mark.parametrize("address", ["localhost", "10.0.0.2:", ":6379", "host:port", "ray://host"])
def test_a_ray_address_must_be_host_and_port(address):
    with pytest.raises(UserError, match=rf"^Ray address '{address}' is not HOST:PORT$"):
        executors._reachable(address)


def test_a_ray_address_is_reached_before_ray_is_asked():
    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        port = listening.getsockname()[1]
        executors._reachable(f"127.0.0.1:{port}")
        executors._reachable(f"ray://127.0.0.1:{port}")  # Ray's client scheme: the host and port after it
    with pytest.raises(UserError, match=rf"^cannot reach the Ray cluster at --ray-address 127\.0\.0\.1:{port}: "):
        executors._reachable(f"127.0.0.1:{port}")  # closed now


class FakeRay:
    """The part of Ray the executor uses: tasks run when submitted, `wait` hands back the oldest."""

    def __init__(self, cpus: float, initialized: bool = False) -> None:
        self.cpus, self.initialized = cpus, initialized
        self.log: list = []

    def is_initialized(self) -> bool:
        return self.initialized

    def init(self, **kwargs) -> None:
        self.log.append(("init", kwargs))
        self.initialized = True

    def shutdown(self) -> None:
        self.log.append(("shutdown",))
        self.initialized = False

    def cluster_resources(self) -> dict:
        return {"CPU": self.cpus}

    def remote(self, fn):
        ray = self

        class Remote:
            @staticmethod
            def remote(spec):
                ray.log.append(("submit", spec))
                return ("ref", spec, fn(spec))

        return Remote

    def wait(self, refs, num_returns):
        assert num_returns == 1
        self.log.append(("in flight", len(refs)))
        return [refs[0]], refs[1:]

    def get(self, ref):
        return ref[2]


def test_ray_keeps_cpus_over_simulator_workers_jobs_in_flight(monkeypatch):
    import sys

    ray = FakeRay(cpus=4)
    monkeypatch.setitem(sys.modules, "ray", ray)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    got = list(run_jobs(str, [10, 11, 12, 13, 14], executor="ray", sim_workers=2))
    assert got == [(0, "10"), (1, "11"), (2, "12"), (3, "13"), (4, "14")]
    # 4 CPUs // 2 simulator actors: two jobs at once, the next submitted as one finishes
    assert [e for e in ray.log if e[0] != "init"] == [
        ("submit", 10), ("submit", 11), ("in flight", 2), ("submit", 12), ("in flight", 2), ("submit", 13),
        ("in flight", 2), ("submit", 14), ("in flight", 2), ("in flight", 1), ("shutdown",)]
    assert ray.log[0] == ("init", {"address": None, "ignore_reinit_error": True, "log_to_driver": False,
                                   "include_dashboard": False})  # a local Ray, started and shut down here


def test_ray_is_left_running_when_it_was_running_or_is_a_cluster(monkeypatch):
    import sys

    running = FakeRay(cpus=2, initialized=True)
    monkeypatch.setitem(sys.modules, "ray", running)
    assert list(run_jobs(str, [1, 2], executor="ray")) == [(0, "1"), (1, "2")]
    assert ("shutdown",) not in running.log and not any(e[0] == "init" for e in running.log)
    assert [e for e in running.log if e[0] == "submit"] == [("submit", 1), ("submit", 2)]  # no actors: all at once
    cluster = FakeRay(cpus=2)
    monkeypatch.setitem(sys.modules, "ray", cluster)
    monkeypatch.setenv("RAY_ADDRESS", "auto")  # the cluster this machine belongs to: not ours to stop
    assert list(run_jobs(str, [1], executor="ray")) == [(0, "1")]
    assert cluster.log[0] == ("init", {"address": "auto", "ignore_reinit_error": True, "log_to_driver": False,
                                       "include_dashboard": False})
    assert ("shutdown",) not in cluster.log


def test_a_failing_ray_start_is_one_line(monkeypatch):
    import sys

    ray = FakeRay(cpus=2)

    def broken(**kwargs):
        raise RuntimeError("Failed to start the GCS.\nsee the log")

    ray.init = broken
    monkeypatch.setitem(sys.modules, "ray", ray)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with pytest.raises(UserError, match=r"^cannot reach the Ray cluster at a new local Ray: Failed to start the "
                                        r"GCS\.$"):
        executors.ensure_ray(None)
    monkeypatch.setitem(sys.modules, "ray", None)  # not installed
    with pytest.raises(UserError, match=r"--executor ray needs the optional extra: pip install -e '\.\[ray\]'"):
        executors.ensure_ray(None)
