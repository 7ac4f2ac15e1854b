"""`pipe compare`: two evaluations of the same held-out trials, side by side, with exact tests.

Two MDE sets (one-shot against rounds, two training seeds, pooled against per task) evaluated with
the same `--seed` plan from the same start states, so their trials pair by seed. Success is compared
on those pairs with McNemar's exact test: only the discordant pairs (a trial one side reached the
goal on and the other did not) carry evidence, and under "no difference" each is either side's with
probability 1/2. Trusted-and-wrong steps do not pair (the two sides plan different steps), so their
rates are compared with Fisher's exact test on the 2 x 2 table of wrong and right steps. Both tests
are two-sided and exact, so they hold for the small counts these comparisons have (a few failures
in hundreds of trials), where normal approximations do not.

Several pairs (one per collection seed, each pair's sides sharing that seed's held-out trials) pool
into one row per task and method: McNemar on every paired trial of every pair, and for trusted and
wrong the exact test stratified by pair, which Fisher's test is the one-pair case of.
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
    margins fixed, of a table no more likely than the observed one (the stratified test of one table)."""
    return stratified_two_sided([(a, b, c, d)])


def _hypergeometric(a: int, b: int, c: int, d: int) -> tuple[int, list[float]]:
    """The law of a table's top-left cell with its margins fixed: its least value, and the
    probability of each value from there on."""
    row, col, n = a + b, a + c, a + b + c + d
    lo, hi = max(0, col - (c + d)), min(row, col)
    total = math.comb(n, col)
    return lo, [math.comb(row, x) * math.comb(n - row, col - x) / total for x in range(lo, hi + 1)]


def stratified_two_sided(tables: list[tuple[int, int, int, int]]) -> float:
    """Exact two-sided p-value that K 2 x 2 tables [[a, b], [c, d]] share an odds ratio of 1 (the exact
    conditional form of the Cochran-Mantel-Haenszel test, R's `mantelhaen.test(exact = TRUE)`): with
    every table's margins fixed, each a is hypergeometric and independent of the others, and the
    p-value is the probability of a sum of the a's no more likely than the observed one. One table
    per pair of evaluations (a collection seed, say) keeps a pair with more steps, or a higher rate on
    both sides, from passing for a difference between the sides, as pooling the counts would let it.
    With one table it is Fisher's exact test."""
    lo_sum, law = 0, [1.0]
    for table in tables:
        lo, pmf = _hypergeometric(*table)
        lo_sum += lo
        law = np.convolve(law, pmf).tolist()
    observed = law[sum(t[0] for t in tables) - lo_sum]
    # a relative tolerance, as R's fisher.test, so sums exactly as likely as the observed one count
    return min(1.0, sum(p for p in law if p <= observed * (1 + 1e-7)))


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


def _shared(a: list[dict], b: list[dict]) -> dict[tuple[str, str], tuple[list[dict], list[dict], list[int]]]:
    """Per (task, method) both evaluations ran, in TASKS x METHODS order: A's and B's trials of the
    seeds both ran (paired by position), and how many trials each ran that the other did not."""
    ka, kb = _by_key(a), _by_key(b)
    out = {}
    for task in TASKS:
        for method in METHODS:
            sa, sb = ka.get((task, method), {}), kb.get((task, method), {})
            seeds = sorted(set(sa) & set(sb))
            if seeds:
                out[(task, method)] = ([sa[s] for s in seeds], [sb[s] for s in seeds],
                                       [len(sa) - len(seeds), len(sb) - len(seeds)])
    return out


def _goals(trials: list[dict]) -> list[bool]:
    return [bool(t["goal_reached"]) for t in trials]


def _row(task: str, method: str, strata: list[tuple[list[dict], list[dict]]]) -> dict:
    """The comparison of one task and method over one or more strata of paired trials: success by
    McNemar on every pair, trusted and wrong by the exact test stratified by stratum."""
    ta = [t for s in strata for t in s[0]]
    tb = [t for s in strata for t in s[1]]
    goal_a, goal_b = _goals(ta), _goals(tb)
    a_only = sum(x and not y for x, y in zip(goal_a, goal_b))
    b_only = sum(y and not x for x, y in zip(goal_a, goal_b))
    judged = [(judged_steps(sa, task), judged_steps(sb, task)) for sa, sb in strata]
    tables = [(ja["trusted_and_wrong"], ja["executed_steps"] - ja["trusted_and_wrong"],
               jb["trusted_and_wrong"], jb["executed_steps"] - jb["trusted_and_wrong"]) for ja, jb in judged]

    def total(key: str) -> list[int]:
        return [sum(j[i][key] for j in judged) for i in (0, 1)]

    n = len(ta)
    return {
        "task": task, "method": method, "trials": n,
        "successes": [sum(goal_a), sum(goal_b)],
        "success_ci95": [list(wilson_interval(sum(goal_a), n)), list(wilson_interval(sum(goal_b), n))],
        "only_a_succeeded": a_only, "only_b_succeeded": b_only,
        "success_p": binomial_two_sided(a_only, a_only + b_only),
        "executed_steps": total("executed_steps"),
        "trusted_and_wrong": total("trusted_and_wrong"),
        "trusted_and_wrong_avoidable": total("trusted_and_wrong_avoidable"),
        "trusted_and_wrong_p": stratified_two_sided(tables),
        "planning_time_s_median": [float(np.median([t["planning_time_s"] for t in ta])),
                                   float(np.median([t["planning_time_s"] for t in tb]))],
    }


def compare_trials(a: list[dict], b: list[dict]) -> list[dict]:
    """One row per (task, method) both evaluations ran, on the trials they share (same seed)."""
    rows = []
    for (task, method), (ta, tb, unshared) in _shared(a, b).items():
        goal_a, goal_b = _goals(ta), _goals(tb)
        rows.append({
            **_row(task, method, [(ta, tb)]),
            # trials one side ran and the other did not (an unfinished evaluation): left out
            "unshared": unshared,
            # trials by number where recorded (pipe eval's --trials index), else by seed
            "failed_only_in_a": [_name(t) for t, x, y in zip(ta, goal_a, goal_b) if y and not x],
            "failed_only_in_b": [_name(t) for t, x, y in zip(ta, goal_a, goal_b) if x and not y],
        })
    return rows


def pool_comparisons(pairs: list[tuple[list[dict], list[dict]]]) -> list[dict]:
    """One row per (task, method) over several pairs of evaluations (one pair per collection seed,
    say, each side evaluated on the same held-out seeds): every pair's shared trials, each pair a
    stratum of the trusted-and-wrong test; `pairs` says how many pairs ran that task and method."""
    strata: dict[tuple[str, str], list[tuple[list[dict], list[dict]]]] = defaultdict(list)
    for a, b in pairs:
        for key, (ta, tb, _) in _shared(a, b).items():
            strata[key].append((ta, tb))
    order = [(task, method) for task in TASKS for method in METHODS]
    return [{**_row(*key, strata[key]), "pairs": len(strata[key])} for key in order if key in strata]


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
