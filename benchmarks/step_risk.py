"""How risky are the steps an evaluation trusted and got wrong? Each plan replayed in other worlds.

    ./run python benchmarks/step_risk.py EVAL_DIR [--task T] [--method ours] [--profiles 20] [--others 8] [--nudge]

An MDE sees the state and the parameters, never the world's physics profile (masses, friction,
restitution drawn per episode). So the deviation it can learn for a step is a distribution over
profiles, and the asymmetric loss (c1 = 3 on underestimates, c2 = 1) makes it learn that
distribution's c1 / (c1 + c2) = 0.75 expectile. This script measures the distribution: it replays
the plan of every trial of `--method` that executed a step trusted and wrong, and of the first
`--others` trials that did not, from the trial's own start (its seed) under the physics profiles of
the evaluation's first `--profiles` trial seeds, and judges every step as the evaluation does
(pipeline.evaluate.trial.judge_steps). It prints, per trial, in how many of those worlds a step
planned with a model was wrong for that model, and then the largest chance of being wrong that a
perfectly learned MDE would still trust at the skill's tolerance (Table 5), given the mean
contact-aware deviations of the replayed right and wrong steps of that skill
(pipeline.train.loss.largest_trusted_risk). A step whose chance of being wrong is below it is
trusted by any MDE trained with this loss, from any collection; so such steps set a floor under the
trusted-and-wrong rate. With --nudge it also replays each plan in the trial's own world with one
step's parameters moved a little, to show whether its outcome is a region or chaos.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.collect.episode import model_pool
from pipeline.evaluate.trial import judge_steps
from pipeline.evaluate.compare import evaluation_trials
from pipeline.train.loss import largest_trusted_risk
from planner import constants as C
from planner.deviation import tolerance, with_contact_penalty
from planner.errors import UserError
from planner.planning import execute_plan
from planner.records import PlanStep
from planner.tasks import Task
from planner.world.world import PybulletWorld
from arguments import count  # benchmarks/ is on the path when a script runs


def planned(step: dict) -> dict:
    """A judged step's verdict on the model it was planned with (wrong, deviation, contact_mismatches)."""
    return step["models"][step["model"]]


def trusted_wrong(trial: dict) -> list[int]:
    """Indexes of the trial's executed steps whose planned model was wrong."""
    return [i for i, e in enumerate(trial["executed"]) if planned(e)["wrong"]]


NUDGE_XY = (-0.004, 0.0, 0.004)  # metres added to a step's x and y parameters
NUDGE_YAW = (-0.03, 0.0, 0.03)  # radians added to its yaw


def plan_steps(trial: dict) -> list[PlanStep]:
    return [PlanStep(s["skill"], np.asarray(s["params"], dtype=float), s["model"], np.empty(0))  # no prediction needed
            for s in trial["plan"]]


def nudged(steps: list[PlanStep], index: int) -> list[list[PlanStep]]:
    """The plan with step `index`'s x, y and yaw moved over the NUDGE grid (27 plans, itself included)."""
    out = []
    for dx, dy, dyaw in itertools.product(NUDGE_XY, NUDGE_XY, NUDGE_YAW):
        params = steps[index].params.copy()
        params[[0, 1, 3]] += (dx, dy, dyaw)  # every skill's parameters start with x, y, z, yaw
        out.append(steps[:index] + [replace(steps[index], params=params)] + steps[index + 1:])
    return out


def replay(task: Task, seed: int, runs: list[tuple[int, list[PlanStep]]]) -> list[tuple[list[dict], bool]]:
    """Each (profile seed, plan) executed from the start of `seed`: its judged steps and whether it
    reached the goal."""
    out = []
    with model_pool(task.name) as pool, PybulletWorld(record=False) as world:
        for profile_seed, steps in runs:
            start = world.reset(task, seed, profile_seed=profile_seed)
            execution = execute_plan(world, task, start, steps)
            out.append((judge_steps(pool, task, execution), execution.goal_reached))
    return out


def any_wrong(judged: list[dict]) -> bool:
    return any(planned(e)["wrong"] for e in judged)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_dir", type=Path, help="an evaluation directory written by `pipe eval --out`")
    ap.add_argument("--task", choices=C.TASKS, help="the task whose trials are replayed (default: the first trial's)")
    ap.add_argument("--method", default="ours", choices=C.METHODS, help="the method whose trials are replayed")
    ap.add_argument("--profiles", type=count(1), default=20, help="worlds per trial: the profiles of this many trial seeds")
    ap.add_argument("--others", type=count(0), default=8, help="trials without a trusted-and-wrong step replayed too")
    ap.add_argument("--nudge", action="store_true", help="also replay each plan in its own world with one step's x "
                    "and y moved by up to 4 mm and its yaw by 0.03 rad (27 plans): the first step trusted and wrong, "
                    "or the last step of a trial without one")
    args = ap.parse_args()
    try:
        trials = [t for t in evaluation_trials(args.eval_dir) if t["method"] == args.method]
    except UserError as e:  # no evaluation there, or a damaged trials.jsonl: the line and what to do
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    task_name = args.task or (trials[0]["task"] if trials else None)
    trials = sorted((t for t in trials if t["task"] == task_name), key=lambda t: t["trial"])
    if not trials:
        print(f"error: {args.eval_dir} has no trials of {args.method}" + (f" on {task_name}" if task_name else "")
              + "; give an evaluation that ran it", file=sys.stderr)
        sys.exit(2)
    task = Task(task_name)
    profile_seeds = [t["seed"] for t in trials[: args.profiles]]
    wrong_trials = [t for t in trials if trusted_wrong(t)]
    others = [t for t in trials if t["executed"] and not trusted_wrong(t)][: args.others]
    print(f"{task.name}, {args.method}: {len(trials)} trials, {len(wrong_trials)} with a step trusted and wrong; "
          f"each plan replayed under {len(profile_seeds)} physics profiles")
    print(f"{'trial':>6} {'in the evaluation':<20} {'replays with a step wrong':>26} {'goal reached':>13}"
          + (f" {'own world, nudged: a step wrong':>32}" if args.nudge else ""))
    deviations: dict[tuple[str, bool], list[float]] = defaultdict(list)
    for kind, group in (("trusted and wrong", wrong_trials), ("right", others)):
        for t in group:
            steps = plan_steps(t)
            runs = replay(task, t["seed"], [(ps, steps) for ps in profile_seeds])
            for judged, _ in runs:
                for e in judged:
                    v = planned(e)
                    deviations[(e["skill"], v["wrong"])].append(with_contact_penalty(v["deviation"], v["contact_mismatches"]))
            bad, reached = sum(any_wrong(j) for j, _ in runs), sum(goal for _, goal in runs)
            line = f"{t['trial']:>6} {kind:<20} {bad:>20}/{len(runs):<5} {reached:>7}/{len(runs):<5}"
            if args.nudge:
                index = (trusted_wrong(t) or [len(t["executed"]) - 1])[0]
                near = replay(task, t["seed"], [(t["seed"], v) for v in nudged(steps, index)])
                line += f" {sum(any_wrong(j) for j, _ in near):>26}/{len(near)}"
            print(line)
    print()
    for skill in sorted({s for s, _ in deviations}):
        right, wrong = deviations.get((skill, False), []), deviations.get((skill, True), [])
        if not right or not wrong:
            continue
        d = tolerance(task.name, skill)
        y_r, y_w = float(np.mean(right)), float(np.mean(wrong))
        print(f"{skill}: replayed steps right {len(right)} (mean deviation {y_r:.3f}), wrong {len(wrong)} "
              f"({y_w:.3f}); at dmax {d:.3f} a perfectly learned MDE trusts a chance of being wrong up to "
              f"{largest_trusted_risk(d, y_r, y_w):.2f}")


if __name__ == "__main__":
    main()
