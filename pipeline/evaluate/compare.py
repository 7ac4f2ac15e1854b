"""`pipe compare`: two evaluations of the same held-out trials, side by side, with exact tests.

Two MDE sets (one-shot against rounds, two training seeds, pooled against per task) evaluated with
the same `--seed` plan from the same start states, so their trials pair by seed. Success is compared
on those pairs with McNemar's exact test: only the discordant pairs (a trial one side reached the
goal on and the other did not) carry evidence, and under "no difference" each is either side's with
probability 1/2. Trusted-and-wrong steps do not pair (the two sides plan different steps), so their
rates are compared with Fisher's exact test on the 2 x 2 table of wrong and right steps. Both tests
are two-sided and exact, so they hold for the small counts these comparisons have (a few failures
in hundreds of trials), where normal approximations do not.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from pipeline.evaluate.results import judged_steps, wilson_interval
from pipeline.runs.kinds import pointer
from pipeline.runs.trials import TRIALS, read_trials
from planner.constants import METHODS, TASKS
from planner.errors import UserError


def binomial_two_sided(k: int, n: int) -> float:
    """Exact two-sided p-value of k successes in n fair coin flips (McNemar's exact test when k and
    n - k are the two kinds of discordant pairs): twice the smaller tail, at most 1."""
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(k, n - k) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def fisher_two_sided(a: int, b: int, c: int, d: int) -> float:
    """Fisher's exact two-sided p-value of the 2 x 2 table [[a, b], [c, d]]: the probability, with the
    margins fixed, of a table no more likely than the observed one."""
    row, col, n = a + b, a + c, a + b + c + d
    lo, hi = max(0, col - (c + d)), min(row, col)

    def prob(x: int) -> float:
        return math.comb(row, x) * math.comb(n - row, col - x) / math.comb(n, col)

    observed = prob(a)
    # a relative tolerance, as R's fisher.test, so tables exactly as likely as the observed one count
    return min(1.0, sum(p for p in map(prob, range(lo, hi + 1)) if p <= observed * (1 + 1e-7)))


def evaluation_trials(path: Path) -> list[dict]:
    """An evaluation directory's trials, every line checked against its schema (pipeline.runs.trials)."""
    path = Path(path)
    if not (path / TRIALS).is_file():
        what = "does not exist" if not path.exists() else f"has no {TRIALS}"
        raise UserError(f"{path} {what}; give an evaluation directory written by `pipe eval --out`"
                        f"{pointer(path, 'evaluation')}")
    return read_trials(path)


def _by_key(trials: list[dict]) -> dict[tuple[str, str], dict[int, dict]]:
    out: dict[tuple[str, str], dict[int, dict]] = defaultdict(dict)
    for t in trials:
        out[(t["task"], t["method"])][t["seed"]] = t
    return out


def _name(trial: dict) -> int:
    return trial["seed"] if trial["trial"] is None else trial["trial"]


def compare_trials(a: list[dict], b: list[dict]) -> list[dict]:
    """One row per (task, method) both evaluations ran, on the trials they share (same seed)."""
    ka, kb = _by_key(a), _by_key(b)
    rows = []
    for task in TASKS:
        for method in METHODS:
            sa, sb = ka.get((task, method), {}), kb.get((task, method), {})
            seeds = sorted(set(sa) & set(sb))
            if not seeds:
                continue
            ta, tb = [sa[s] for s in seeds], [sb[s] for s in seeds]
            goal_a = [bool(t["goal_reached"]) for t in ta]
            goal_b = [bool(t["goal_reached"]) for t in tb]
            a_only = sum(x and not y for x, y in zip(goal_a, goal_b))
            b_only = sum(y and not x for x, y in zip(goal_a, goal_b))
            ja, jb = judged_steps(ta, task), judged_steps(tb, task)
            wa, na = ja["trusted_and_wrong"], ja["executed_steps"]
            wb, nb = jb["trusted_and_wrong"], jb["executed_steps"]
            rows.append({
                "task": task, "method": method, "trials": len(seeds),
                # trials one side ran and the other did not (an unfinished evaluation): left out
                "unshared": [len(sa) - len(seeds), len(sb) - len(seeds)],
                "successes": [sum(goal_a), sum(goal_b)],
                "success_ci95": [list(wilson_interval(sum(goal_a), len(seeds))),
                                 list(wilson_interval(sum(goal_b), len(seeds)))],
                "only_a_succeeded": a_only, "only_b_succeeded": b_only,
                # trials by number where recorded (pipe eval's --trials index), else by seed
                "failed_only_in_a": [_name(t) for t, x, y in zip(ta, goal_a, goal_b) if y and not x],
                "failed_only_in_b": [_name(t) for t, x, y in zip(ta, goal_a, goal_b) if x and not y],
                "success_p": binomial_two_sided(a_only, a_only + b_only),
                "executed_steps": [na, nb],
                "trusted_and_wrong": [wa, wb],
                "trusted_and_wrong_avoidable": [ja["trusted_and_wrong_avoidable"], jb["trusted_and_wrong_avoidable"]],
                "trusted_and_wrong_p": fisher_two_sided(wa, na - wa, wb, nb - wb),
                "planning_time_s_median": [float(np.median([t["planning_time_s"] for t in ta])),
                                           float(np.median([t["planning_time_s"] for t in tb]))],
            })
    return rows


def trusted_and_wrong_text(row: dict, side: int) -> str:
    """A row's trusted-and-wrong steps of side 0 (A) or 1 (B): wrong/executed (avoidable)."""
    return (f"{row['trusted_and_wrong'][side]}/{row['executed_steps'][side]} "
            f"({row['trusted_and_wrong_avoidable'][side]})")


def require_shared(rows: list[dict], a: str, b: str) -> list[dict]:
    """The rows, or one line saying why there is nothing to compare."""
    if not rows:
        raise UserError(f"{a} and {b} share no trial of the same task, method and seed; evaluate both "
                        f"with the same --seed (and the same --task and --methods)")
    return rows
