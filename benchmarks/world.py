"""World speed: physics steps per second and median wall time per skill execution.

    ./run python benchmarks/world.py [--seeds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from planner.reference_plan import run_reference_plan
from planner.tasks import Task
from planner.world.world import PybulletWorld


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    print(f"{'task':<15} {'skill':<15} {'runs':>4} {'median wall s':>14} {'median sim s':>13}")
    for name in ("rod-in-box", "rod-in-drawer"):
        task = Task(name)
        per_skill: dict[str, list[tuple[float, float]]] = {}
        steps = 0
        wall = 0.0
        with PybulletWorld(record=True) as world:
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                run = run_reference_plan(world, task, seed)
                wall += time.perf_counter() - t0
                steps += world.ctl.total_steps
                for o in run.outcomes:
                    per_skill.setdefault(o.skill, []).append((o.wall_time_s, o.exec_time_s))
            t0 = time.perf_counter()
            world.ctl.step(2000)  # bare physics, arm holding its pose
            raw = 2000 / (time.perf_counter() - t0)
        for skill, xs in per_skill.items():
            print(f"{name:<15} {skill:<15} {len(xs):>4} {statistics.median(w for w, _ in xs):>14.3f} "
                  f"{statistics.median(s for _, s in xs):>13.2f}")
        print(f"{name:<15} {'(all)':<15} world steps/s: {raw:,.0f} bare physics, "
              f"{steps / wall:,.0f} within skills (incl. reset, IK, recording)")


if __name__ == "__main__":
    main()
