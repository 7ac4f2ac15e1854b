"""World speed: physics steps per second and median time per skill execution.

    ./run python benchmarks/world.py [--seeds 5]

The step rates are from CPU seconds of this process (time.process_time), so that other work on a
shared machine does not inflate them; pybullet in DIRECT mode is single-threaded. The per-skill
table gives each execution's wall time and simulated time. Per task it prints the step rate of
  bare physics       the scene after the last episode stepped alone (arm holding its pose);
  within skills      all steps of the reference plan over the whole time of the plan (reset, IK,
                     recording at 25 Hz included), as before;
  skills only        the skills' steps over the skills' time;
  physics alone      the plan's steps over the time spent inside stepSimulation during the plan
                     (grasp and drop contacts make these steps dearer than the resting scene's);
and each as a share of the bare rate.
"""

from __future__ import annotations

import argparse
import statistics
import time

import planner.world.controller as controller_module
from planner.reference_plan import run_reference_plan
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.world import PybulletWorld
from arguments import count  # benchmarks/ is on the path when a script runs
from timed_bullet import TimedBullet


class _TimedWorld(PybulletWorld):
    """Sums the CPU time and the steps of the skill executions."""

    skill_cpu = 0.0
    skill_steps = 0

    def execute(self, skill, params):
        n0 = self.ctl.total_steps
        t0 = time.process_time()
        out = super().execute(skill, params)
        self.skill_cpu += time.process_time() - t0
        self.skill_steps += self.ctl.total_steps - n0
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=count(1), default=5, help="episode seeds whose reference plans are executed per task")
    args = ap.parse_args()
    print(f"{'task':<15} {'skill':<15} {'runs':>4} {'median wall s':>14} {'median sim s':>13}")
    for name in ("rod-in-box", "rod-in-drawer"):
        task = Task(name)
        per_skill: dict[str, list[tuple[float, float]]] = {}
        steps = 0
        cpu = 0.0
        with _TimedWorld(record=True) as world:
            for seed in range(args.seeds):
                t0 = time.process_time()
                run = run_reference_plan(world, task, seed)
                cpu += time.process_time() - t0
                steps += world.ctl.total_steps
                for o in run.outcomes:
                    per_skill.setdefault(o.skill, []).append((o.wall_time_s, o.exec_time_s))
            t0 = time.process_time()
            world.ctl.step(2000)  # bare physics, arm holding its pose
            raw = 2000 / (time.process_time() - t0)
            skills_only = world.skill_steps / world.skill_cpu
            timed = TimedBullet()  # the same skills again, timing their physics
            controller_module.p = timed
            try:
                phys_steps = 0
                for seed in range(args.seeds):
                    run_reference_plan(world, task, seed)
                    phys_steps += world.ctl.total_steps
            finally:
                controller_module.p = p
        for skill, xs in per_skill.items():
            print(f"{name:<15} {skill:<15} {len(xs):>4} {statistics.median(w for w, _ in xs):>14.3f} "
                  f"{statistics.median(s for _, s in xs):>13.2f}")
        rates = [("within skills", steps / cpu), ("skills only", skills_only),
                 ("physics alone", phys_steps / timed.inside)]
        print(f"{name:<15} {'(all)':<15} world steps/s: {raw:,.0f} bare physics, "
              + ", ".join(f"{r:,.0f} {what} ({r / raw:.0%})" for what, r in rates))


if __name__ == "__main__":
    main()
