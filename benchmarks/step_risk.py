"""How risky are the steps an evaluation trusted and got wrong? Each plan replayed in other worlds.

    ./run python benchmarks/step_risk.py EVAL_DIR [--method ours] [--profiles 20] [--others 8]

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
contact-aware deviations of the replayed right and wrong steps of that skill:

    p* = (1 - tau)(dmax - y_right) / (tau (y_wrong - dmax) + (1 - tau)(dmax - y_right)),  tau = 0.75.

A step whose chance of being wrong is below p* is trusted by any MDE trained with this loss, from
any collection; so such steps set a floor under the trusted-and-wrong rate.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from pipeline.collect.episode import model_pool
from pipeline.evaluate.trial import judge_steps
from pipeline.runs.trials import latest_trials
from pipeline.train.loss import largest_trusted_risk
from planner import constants as C
from planner.deviation import tolerance
from planner.planning import execute_plan
from planner.records import PlanStep
from planner.tasks import Task
from planner.world.world import PybulletWorld


def trusted_wrong(trial: dict) -> list[int]:
    """Indexes of the trial's executed steps whose planned model was wrong."""
    return [i for i, e in enumerate(trial["executed"]) if e["models"][e["model"]]["wrong"]]


def replay(task: Task, trial: dict, profile_seeds: list[int]) -> list[tuple[list[dict], bool]]:
    """The trial's plan from its start under each profile: each replay's judged steps and whether
    it reached the goal."""
    steps = [PlanStep(s["skill"], np.asarray(s["params"], dtype=float), s["model"], np.empty(0))  # no prediction needed
             for s in trial["plan"]]
    out = []
    with model_pool(task.name) as pool, PybulletWorld(record=False) as world:
        for ps in profile_seeds:
            start = world.reset(task, trial["seed"], profile_seed=ps)
            execution = execute_plan(world, task, start, steps)
            out.append((judge_steps(pool, task, execution), execution.goal_reached))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_dir", type=Path, help="an evaluation directory written by `pipe eval --out`")
    ap.add_argument("--method", default="ours", help="the method whose trials are replayed")
    ap.add_argument("--profiles", type=int, default=20, help="worlds per trial: the profiles of this many trial seeds")
    ap.add_argument("--others", type=int, default=8, help="trials without a trusted-and-wrong step replayed too")
    args = ap.parse_args()
    trials = sorted((t for t in latest_trials(args.eval_dir) if t["method"] == args.method), key=lambda t: t["trial"])
    if not trials:
        print(f"error: {args.eval_dir} has no trials of {args.method}; give an evaluation that ran it", file=sys.stderr)
        sys.exit(2)
    task = Task(trials[0]["task"])
    profile_seeds = [t["seed"] for t in trials[: args.profiles]]
    wrong_trials = [t for t in trials if trusted_wrong(t)]
    others = [t for t in trials if t["executed"] and not trusted_wrong(t)][: args.others]
    print(f"{task.name}, {args.method}: {len(trials)} trials, {len(wrong_trials)} with a step trusted and wrong; "
          f"each plan replayed under {len(profile_seeds)} physics profiles")
    print(f"{'trial':>6} {'in the evaluation':<26} {'replays with a step wrong':>26} {'goal reached':>13}")
    deviations: dict[tuple[str, bool], list[float]] = defaultdict(list)
    for kind, group in (("trusted and wrong", wrong_trials), ("right", others)):
        for t in group:
            runs = replay(task, t, profile_seeds)
            for judged, _ in runs:
                for e in judged:
                    v = e["models"][e["model"]]
                    deviations[(e["skill"], v["wrong"])].append(v["deviation"] + C.CONTACT_PENALTY * v["contact_mismatches"])
            bad = sum(any(e["models"][e["model"]]["wrong"] for e in judged) for judged, _ in runs)
            reached = sum(goal for _, goal in runs)
            print(f"{t['trial']:>6} {kind:<26} {bad:>20}/{len(runs):<5} {reached:>7}/{len(runs):<5}")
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
