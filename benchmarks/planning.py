"""Planning time per method on the same seeds, as ratios to simulator-only; or simulator-only planning
with the simulator in-process against a pool of simulator workers.

    ./run python benchmarks/planning.py --mdes out/small/mdes [--seeds 5] [--task rod-in-box]
    ./run python benchmarks/planning.py --sim-workers 2 [--seeds 5]      # 1 against 2 simulator workers
    ./run python benchmarks/planning.py --sim-workers 2 --sim-backend ray  # the workers as Ray actors

Without --mdes, ours and one-queue run with every precondition true (they then trust the fastest
model everywhere), which says little; give the MDEs of a reproduction.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from pipeline.seeds import job_seed
from planner.constants import METHODS, TASKS
from planner.planning import ModelPool, PlannerSettings, plan_from
from planner.tasks import Task
from planner.world.world import PybulletWorld
from arguments import count  # benchmarks/ is on the path when a script runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mdes", type=Path, default=None, help="trained MDEs (`pipe train --out`); without them every precondition is true")
    ap.add_argument("--seeds", type=count(1), default=5, help="trial seeds planned per task and method")
    ap.add_argument("--task", choices=TASKS, action="append", help="only this task (repeatable; default: both)")
    ap.add_argument("--max-expansions", type=count(1), default=200, help="the planner's expansion budget per plan")
    ap.add_argument("--sim-workers", type=count(1), default=None,
                    help="compare simulator-only planning with the simulator in-process and in this many workers")
    ap.add_argument("--sim-backend", choices=("process", "ray"), default="process",
                    help="the workers as local processes or as Ray actors (on a local Ray started here)")
    args = ap.parse_args()
    tasks = args.task or TASKS
    mdes = load_mdes(ap, args.mdes, tasks) if args.mdes else dict.fromkeys(tasks)  # before any work
    settings = PlannerSettings(timeout_s=300.0, max_expansions=args.max_expansions)
    if args.sim_workers:
        if args.sim_backend == "ray":
            import ray

            ray.init(include_dashboard=False, log_to_driver=False)
        return compare_sim_workers(tasks, args.seeds, settings, args.sim_workers, args.sim_backend)
    print(f"{'task':<14} {'method':<16} {'found':>6} {'median s':>10} {'p90 s':>8} {'ratio to sim-only':>18}")
    for name in tasks:
        task, pre = Task(name), mdes[name]
        pool = ModelPool(task)
        times: dict[str, list[float]] = {m: [] for m in METHODS}
        found: dict[str, int] = {m: 0 for m in METHODS}
        with PybulletWorld(record=False) as world:
            for i in range(args.seeds):
                seed = job_seed(0, "eval", name, i)
                start = world.reset(task, seed)
                for m in METHODS:
                    r = plan_from(task, start, m, pool, pre, settings, seed)
                    times[m].append(r.stats.planning_time_s)
                    found[m] += r.plan_found
        base = statistics.median(times["simulator-only"])
        for m in METHODS:
            med = statistics.median(times[m])
            p90 = sorted(times[m])[int(0.9 * (len(times[m]) - 1))]
            print(f"{name:<14} {m:<16} {found[m]:>3}/{args.seeds:<2} {med:>10.3f} {p90:>8.3f} {med / base:>18.3f}")
        pool.close()


def load_mdes(ap: argparse.ArgumentParser, mdes_dir: Path, tasks) -> dict:
    """Each task's MDE set, checked in full by its loader; a missing, damaged or incomplete one is
    argparse's one-line error, as `pipe` says it."""
    from planner.errors import UserError
    from planner.mde import MDESet

    try:
        return {name: MDESet.load(mdes_dir, name) for name in tasks}
    except UserError as e:
        ap.error(str(e))


def compare_sim_workers(tasks, seeds: int, settings: PlannerSettings, workers: int, backend: str) -> None:
    """Simulator-only plans from the same starts with 1 and `workers` simulator workers (processes or
    Ray actors): the same plans (checked), and the median planning time of each with their ratio."""
    print(f"{'task':<14} {'seeds':>5} {'1 worker: median s':>19} {f'{workers} workers: median s':>20} {'speed-up':>9}")
    for name in tasks:
        task = Task(name)
        times: dict[int, list[float]] = {1: [], workers: []}
        with PybulletWorld(record=False) as world, ModelPool(task) as one, ModelPool(task, workers, backend) as many:
            many.get("simulator")  # start the workers before the clock runs, as a long job would
            for i in range(seeds):
                seed = job_seed(0, "eval", name, i)
                start = world.reset(task, seed)
                a = plan_from(task, start, "simulator-only", one, None, settings, seed)
                b = plan_from(task, start, "simulator-only", many, None, settings, seed)
                same = [(s.skill, s.params.tolist(), s.model) for s in a.steps] == [
                    (s.skill, s.params.tolist(), s.model) for s in b.steps]
                if not same or a.stop_reason != b.stop_reason:
                    raise SystemExit(f"{name} seed {seed}: the pool planned differently; a simulator prediction "
                                     f"must depend on its state and parameters alone (planner/models/simulator.py)")
                times[1].append(a.stats.planning_time_s)
                times[workers].append(b.stats.planning_time_s)
        m1, mn = statistics.median(times[1]), statistics.median(times[workers])
        print(f"{name:<14} {seeds:>5} {m1:>19.2f} {mn:>20.2f} {m1 / mn:>8.2f}x")


if __name__ == "__main__":
    main()
