"""Running independent jobs: serially, in a local process pool, or on a Ray cluster.

Every job is a picklable top-level function applied to one picklable spec; results come back as
they finish (with their index), so callers record progress and write outputs in any order.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from planner.errors import UserError

EXECUTORS = ("local", "ray")


def check_executor(executor: str, workers: int) -> None:
    if executor not in EXECUTORS:
        raise UserError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    if workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")


def check_sim_workers(executor: str, workers: int, sim_workers: int) -> None:
    """Simulator workers are local processes: with `workers` jobs at once, each job's pool adds
    `sim_workers` busy processes, and more of them than cores only queue for the same cores."""
    cores = os.cpu_count() or 1
    if sim_workers < 1:
        raise UserError(f"--sim-workers must be at least 1, got {sim_workers}")
    if sim_workers > 1 and executor == "ray":
        raise UserError("--sim-workers runs local processes; with --executor ray scale with the cluster's "
                        "workers instead (--sim-workers 1)")
    if sim_workers > 1 and workers * sim_workers > cores:
        raise UserError(f"--workers {workers} x --sim-workers {sim_workers} = {workers * sim_workers} busy "
                        f"processes on {cores} cores; keep their product at most {cores} "
                        f"(e.g. --workers 1 --sim-workers {cores})")


def run_jobs(fn: Callable[[Any], Any], specs: Sequence[Any], *, workers: int = 1, executor: str = "local",
             ray_address: str | None = None) -> Iterator[tuple[int, Any]]:
    """Yield (index into specs, result) as jobs finish."""
    check_executor(executor, workers)
    if not specs:
        return
    if executor == "ray":
        yield from _run_ray(fn, specs, ray_address)
    elif workers == 1:
        for i, spec in enumerate(specs):
            yield i, fn(spec)
    else:
        # spawn: workers start clean (no inherited pybullet clients or torch threads)
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(fn, spec): i for i, spec in enumerate(specs)}
            handed: set[cf.Future] = set()
            try:
                for fut in cf.as_completed(futures):
                    handed.add(fut)
                    yield futures[fut], fut.result()
            except GeneratorExit:  # the caller stopped listening: nothing more can be handed over
                for f in futures:
                    f.cancel()
                raise
            except BaseException:
                # Ctrl-C or a failed job: no job starts any more, and every job that finishes
                # (or had finished unseen) is still handed over, so its output gets recorded
                for f in futures:
                    f.cancel()
                cf.wait(futures)
                for f in futures:
                    if f not in handed and not f.cancelled() and f.exception() is None:
                        yield futures[f], f.result()
                raise


def hand_over(jobs: Iterator[tuple[int, Any]], handle: Callable[[int, Any], None]) -> None:
    """Give every result of `run_jobs` to `handle` (which records it). A Ctrl-C usually lands while
    the pool waits, and the pool then stops starting jobs and still hands over those that finish; one
    that lands inside `handle` instead is passed into the pool, so the same happens."""
    try:
        for i, result in jobs:
            handle(i, result)
    except KeyboardInterrupt:
        if getattr(jobs, "gi_frame", None) is not None:  # suspended at a yield: the pool has not seen it
            try:
                i, result = jobs.throw(KeyboardInterrupt())
                handle(i, result)
                for i, result in jobs:
                    handle(i, result)
            except KeyboardInterrupt:
                pass
        raise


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


def _run_ray(fn, specs, address: str | None) -> Iterator[tuple[int, Any]]:
    import ray

    started_here = ensure_ray(address)
    try:
        remote = ray.remote(fn)
        refs = {remote.remote(spec): i for i, spec in enumerate(specs)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)
    finally:
        if started_here and ray_address(address) is None:
            ray.shutdown()
