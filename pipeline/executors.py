"""Running independent jobs: serially, in a local process pool, or on a Ray cluster.

Every job is a picklable top-level function applied to one picklable spec; results come back as
they finish (with their index), so callers record progress and write outputs in any order.
"""

from __future__ import annotations

import concurrent.futures as cf
import itertools
import multiprocessing as mp
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from planner.errors import UserError
from planner.schema import one_of

EXECUTORS = ("local", "ray")
Executor = one_of(EXECUTORS, "executor")  # the declared field of the requests that run jobs


def check_executor(executor: str, ray_address: str | None = None, workers: int = 1) -> None:
    """The rules between declared fields: a Ray address only with the Ray executor, a local pool's size
    only without it (each would be ignored)."""
    if ray_address is not None and executor != "ray":  # the jobs would run here
        raise UserError(f"--ray-address {ray_address} needs --executor ray; without it the jobs run on this machine")
    if workers > 1 and executor == "ray":  # the cluster's CPUs bound the jobs in flight (_run_ray)
        raise UserError(f"--workers {workers} sizes the local process pool; with --executor ray the cluster's CPUs "
                        "decide how many jobs run at once: leave --workers out")


def check_sim_workers(executor: str, workers: int | None, sim_workers: int) -> None:
    """Local simulator workers are processes: with `workers` jobs at once (None: one plan, a command
    without --workers), each job's pool adds `sim_workers` busy processes, and more of them than cores
    only queue for the same cores. On Ray they are actors, and the cluster's CPUs bound the jobs in
    flight instead (`_run_ray`)."""
    cores = os.cpu_count() or 1
    if sim_workers > 1 and executor == "local" and (workers or 1) * sim_workers > cores:
        if workers is None:  # one plan (pipe plan): no --workers to trade against
            raise UserError(f"--sim-workers {sim_workers}: more busy processes than the {cores} cores; keep it "
                            f"at most {cores}")
        raise UserError(f"--workers {workers} x --sim-workers {sim_workers} = {workers * sim_workers} busy "
                        f"processes on {cores} cores; keep their product at most {cores} "
                        f"(e.g. --workers 1 --sim-workers {cores})")


def sim_backend(executor: str) -> str:
    """Where a job's simulator workers run (planner.models.sim_pools.simulator_pool): as Ray actors
    when the job itself runs on Ray, else as local processes."""
    return "ray" if executor == "ray" else "process"


def run_jobs(fn: Callable[[Any], Any], specs: Sequence[Any], *, workers: int = 1, executor: str = "local",
             ray_address: str | None = None, sim_workers: int = 1) -> Iterator[tuple[int, Any]]:
    """Yield (index into specs, result) as jobs finish. `sim_workers` > 1 tells Ray how many
    simulator actors each job starts."""
    if not specs:
        return
    if executor == "ray":
        yield from _run_ray(fn, specs, ray_address, sim_workers)
    elif workers == 1:
        for i, spec in enumerate(specs):
            yield i, fn(spec)
    else:
        # spawn: workers start clean (no inherited pybullet clients or torch threads). A terminal's
        # Ctrl-C reaches the whole process group: the workers ignore it and finish the job they hold,
        # which is then handed over below, so no finished output is left unrecorded
        context = mp.get_context("spawn")
        stop = context.Event()
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start_worker,
                                    initargs=(stop,)) as pool:
            futures = {pool.submit(_unless_stopped, fn, spec): i for i, spec in enumerate(specs)}
            handed: set[cf.Future] = set()
            try:
                for fut in cf.as_completed(futures):
                    handed.add(fut)
                    yield futures[fut], fut.result()
            except GeneratorExit:  # the caller stopped listening: nothing more can be handed over
                stop.set()
                for f in futures:
                    f.cancel()
                raise
            except BaseException:
                # Ctrl-C or a failed job: no job starts any more (not even those the pool had already
                # queued for its workers, which cancel() cannot take back), and every job that
                # finishes (or had finished unseen) is still handed over, so its output gets recorded
                stop.set()
                for f in futures:
                    f.cancel()
                cf.wait(futures)
                for f in futures:
                    if f in handed or f.cancelled() or f.exception() is not None:
                        continue
                    result = f.result()
                    if not isinstance(result, NotStarted):
                        yield futures[f], result
                raise


class NotStarted:
    """The result of a job a worker took after the run was stopped: it did not run."""


_STOP = None  # a worker's copy of the pool's stop event


def _start_worker(stop) -> None:
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _unless_stopped(fn: Callable[[Any], Any], spec: Any) -> Any:
    return NotStarted() if _STOP is not None and _STOP.is_set() else fn(spec)


def hand_over(jobs: Iterator[tuple[int, Any]], handle: Callable[[int, Any], None]) -> None:
    """Give every result of `run_jobs` to `handle` (which records it). A Ctrl-C usually lands while
    the pool waits, and the pool then stops starting jobs and still hands over those that finish; one
    that lands while `handle` records a result waits until it has recorded it (`_whole`), and is then
    passed into the pool, so the same happens."""
    try:
        for i, result in jobs:
            _whole(handle, i, result)
    except KeyboardInterrupt:
        if getattr(jobs, "gi_frame", None) is not None:  # suspended at a yield: the pool has not seen it
            try:
                i, result = jobs.throw(KeyboardInterrupt())
                _whole(handle, i, result)
                for i, result in jobs:
                    _whole(handle, i, result)
            except KeyboardInterrupt:  # a second Ctrl-C: stop at once (a result's file without its
                pass                   # record is listed again by the next run, pipeline.runs.run_dir)
        raise


def _whole(handle: Callable[[int, Any], None], i: int, result: Any) -> None:
    """handle(i, result) run to its end: a Ctrl-C that comes meanwhile is raised once it returns. Cut
    short, a record would be half made: an episode's file written and its manifest line taken back as
    cut. Only where Python's own Ctrl-C handler is in place (in the main thread, not ignored)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        handle(i, result)
        return
    came: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: came.append(signum))
    try:
        handle(i, result)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if came:
        raise KeyboardInterrupt


def _reachable(address: str) -> None:
    """ray.init on an unreachable address retries for minutes; a plain connect fails at once."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"Ray address {address!r} is not HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=3).close()
    except OSError as e:
        raise UserError(f"cannot reach the Ray cluster at --ray-address {address}: {e}") from None


def ray_address(address: str | None) -> str | None:
    """Ray's own conventions: --ray-address, else the RAY_ADDRESS environment variable; `auto` is the
    cluster this machine belongs to (started with `ray start`); None starts a local Ray."""
    return address or os.environ.get("RAY_ADDRESS") or None


def ensure_ray(address: str | None) -> bool:
    """Import Ray and connect (or start a local Ray when no address is given); True if this call
    started it. Fails with a user error before any job runs."""
    try:
        import ray
    except ImportError:
        raise UserError("--executor ray needs the optional extra: pip install -e '.[ray]'") from None
    if ray.is_initialized():
        return False
    address = ray_address(address)
    if address and address != "auto":
        _reachable(address)
    try:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False, include_dashboard=False)
    except Exception as e:  # ray raises ConnectionError, RuntimeError, ValueError... for a bad cluster
        if address == "auto":
            raise UserError("no Ray cluster runs on this machine (--ray-address auto / RAY_ADDRESS=auto); start "
                            "one with `ray start --head` or give HOST:PORT") from None
        raise UserError(f"cannot reach the Ray cluster at {address or 'a new local Ray'}: "
                        f"{str(e).splitlines()[0]}") from None
    return True


def ray_jobs_in_flight(cluster_cpus: float, n_jobs: int, sim_workers: int) -> int:
    """Jobs submitted at once. Without simulator actors Ray's own CPU accounting bounds the jobs
    that run, so all are submitted. With them a job mostly waits on its actors (which ask for no CPU),
    and Ray lends a waiting task's CPU to the next one: unbounded, every job would start at once, each
    with its actors. So at most cluster CPUs // sim workers jobs are in flight."""
    if sim_workers <= 1:
        return n_jobs
    return max(1, min(n_jobs, int(cluster_cpus) // sim_workers))


def _run_ray(fn, specs, address: str | None, sim_workers: int = 1) -> Iterator[tuple[int, Any]]:
    import ray

    started_here = ensure_ray(address)
    try:
        remote = ray.remote(fn)
        window = ray_jobs_in_flight(ray.cluster_resources().get("CPU", 1), len(specs), sim_workers)
        waiting = iter(enumerate(specs))
        refs: dict[Any, int] = {}

        def submit(n: int) -> None:
            for i, spec in itertools.islice(waiting, n):
                refs[remote.remote(spec)] = i

        submit(window)
        while refs:
            (ref,), _ = ray.wait(list(refs), num_returns=1)
            i = refs.pop(ref)
            submit(1)
            yield i, ray.get(ref)
    finally:
        if started_here and ray_address(address) is None:
            ray.shutdown()
