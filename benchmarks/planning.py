"""Planning time per method on the same seeds, as ratios to simulator-only.

    ./run python benchmarks/planning.py --mdes out/small/mdes [--seeds 5] [--task rod-in-box]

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mdes", type=Path, default=None)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--task", choices=TASKS, action="append")
    ap.add_argument("--max-expansions", type=int, default=200)
    args = ap.parse_args()
    settings = PlannerSettings(timeout_s=300.0, max_expansions=args.max_expansions)
    print(f"{'task':<14} {'method':<16} {'found':>6} {'median s':>10} {'p90 s':>8} {'ratio to sim-only':>18}")
    for name in args.task or TASKS:
        task = Task(name)
        pre = None
        if args.mdes:
            from planner.mde import MDESet

            pre = MDESet.load(args.mdes, name)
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


if __name__ == "__main__":
    main()
