"""Aggregating trials into results per task and method (success with Wilson intervals, planning time,
model use)."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from planner.constants import METHODS, TASK_MODELS, TASKS


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(trials: list[dict]) -> dict:
    """results.json: {task: {method: {...}}} in the canonical task and method order."""
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for t in trials:
        groups[(t["task"], t["method"])].append(t)
    out: dict[str, dict] = {}
    for task in TASKS:
        for method in METHODS:
            ts = sorted(groups.get((task, method), []), key=lambda t: t["seed"])
            if not ts:
                continue
            n, k = len(ts), sum(bool(t["goal_reached"]) for t in ts)
            times = np.array([t["planning_time_s"] for t in ts])
            evals: dict[str, int] = defaultdict(int)
            per_skill: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
            for t in ts:
                for skill, per in t["model_evals"].items():
                    for model, c in per.items():
                        evals[model] += c
                        per_skill[skill][model] += c
            lo, hi = wilson_interval(k, n)
            out.setdefault(task, {})[method] = {
                "trials": n,
                "plan_found": sum(bool(t["plan_found"]) for t in ts),
                "successes": k,
                "success_rate": k / n,
                "success_ci95": [round(lo, 4), round(hi, 4)],
                "planning_time_s": {"median": float(np.median(times)), "p90": float(np.percentile(times, 90)),
                                    "mean": float(times.mean())},
                "model_evals": {m: evals[m] for m in sorted(evals)},
                "model_evals_per_trial": {m: evals[m] / n for m in sorted(evals)},
                "model_evals_per_skill": {s: dict(v) for s, v in per_skill.items()},
                "model_use_per_skill": model_use(ts),
                "judged": judged_steps(ts, task),
                "seeds": [t["seed"] for t in ts],
            }
    return out


def model_use(trials: list[dict]) -> dict[str, dict[str, float]]:
    """Per skill, the share of the found plans' steps planned with each model."""
    counts: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for t in trials:
        for step in t["plan"]:
            counts[step["skill"]][step["model"]] += 1
    return {skill: {m: c / sum(per.values()) for m, c in sorted(per.items())} for skill, per in sorted(counts.items())}


def judged_steps(trials: list[dict], task: str) -> dict:
    """On the executed steps: how often the model a step was planned with was wrong (for ours and
    one-queue: trusted and wrong), and how often the faster models it was not planned with would
    have been right (distrusted and right). A trusted-and-wrong step is avoidable when another model
    was right on it: choosing models better could have mended it, where a step no model got right
    could only have been mended by other skill parameters. Models run slowest to fastest in TASK_MODELS."""
    order = TASK_MODELS[task]
    steps = [s for t in trials for s in t["executed"]]
    wrong_steps = [s for s in steps if s["models"][s["model"]]["wrong"]]
    used_wrong = len(wrong_steps)
    avoidable = sum(any(not v["wrong"] for v in s["models"].values()) for s in wrong_steps)
    faster = [(s, m) for s in steps for m in order[order.index(s["model"]) + 1:]] if steps else []
    right_faster = sum(not s["models"][m]["wrong"] for s, m in faster if m in s["models"])
    per_model: dict[str, dict[str, int]] = defaultdict(lambda: {"steps": 0, "wrong": 0})
    for s in steps:
        per_model[s["model"]]["steps"] += 1
        per_model[s["model"]]["wrong"] += bool(s["models"][s["model"]]["wrong"])
    return {
        "executed_steps": len(steps),
        "trusted_and_wrong": used_wrong,
        "trusted_and_wrong_rate": used_wrong / len(steps) if steps else None,
        "trusted_and_wrong_ci95": [round(x, 4) for x in wilson_interval(used_wrong, len(steps))],
        "trusted_and_wrong_avoidable": avoidable,
        "distrusted_faster": len(faster),
        "distrusted_and_right": right_faster,
        "distrusted_and_right_rate": right_faster / len(faster) if faster else None,
        "per_model": {m: dict(v) for m, v in sorted(per_model.items())},
    }


def time_ratio(results: dict, task: str, method: str, baseline: str = "simulator-only") -> float | None:
    """Median planning time of a method over the baseline's, on the same seeds."""
    r = results.get(task, {})
    if method not in r or baseline not in r:
        return None
    base = r[baseline]["planning_time_s"]["median"]
    return r[method]["planning_time_s"]["median"] / base if base > 0 else None
