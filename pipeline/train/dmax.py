"""dmax chosen from data: the largest threshold whose precondition keeps its promise on held-out rows.

The precondition "MDE(s, a) < dmax" promises that the model's deviation stays under the task's
tolerance (planner.deviation.tolerance). On the validation split, rows sorted by predicted
deviation, accepting the k lowest has precision = (rows among them under the tolerance) / k. dmax is
placed just above the largest k whose precision reaches the target, halfway to the next
prediction, which is a row where the model was wrong: the data bracket the threshold from both
sides, and it may lie above the tolerance where the MDE overestimates (the asymmetric loss makes
it do so). When every validation row can be accepted nothing brackets it from above, so dmax stays
at the tolerance: a few right rows cannot show how far the MDE may be trusted beyond it. (Measured
on the paper recipe: taking the largest prediction of four right RodInBox validation rows instead,
0.138 m, trusted the pick-and-place model for drops after end grasps, which it predicts at
0.134-0.167 m and gets wrong.) When not even the lowest row keeps the promise, dmax sits at the
lowest prediction or the tolerance, whichever is lower: nothing like what was seen is trusted. That
can be <= 0, where the MDE predicts a negative deviation for a wrong row: the threshold stays there
rather than at some small positive number, which would trust that very row.

Mode `capped` takes the same choice but lets it exceed the tolerance only when the accepted rows
could show the precision target at all: at least 1 / (1 - target) of them (20 at 0.95), since with
fewer a single wrong row among them is already below target. With fewer it is capped at the
tolerance. (Measured on the paper recipe in three rounds: round 2 placed LiftAndDrop's dmax at
0.102 m, halfway between two right validation rows and a wrong one, and trusted rim drops.)

Mode `tested` is `capped`, and keeps the tolerance where the data would put dmax below every
validation row (the row the MDE rated safest was wrong, so the planner would never trust the model)
unless the rows the tolerance accepts hold more wrong ones than the precision target leaves to
chance: a one-sided binomial test at level DMAX_EVIDENCE_LEVEL (with a 95 % target, two wrong among
up to seven such rows, never a single one). A dmax the data place between a right row and a wrong
one it keeps: the ranking shows a boundary there. (Measured: on the paper recipe one wrong RodInBox
Pick among four validation rows, the one rated safest, put dmax below every row and sent 95 % of
ours' Picks to the simulator; in the kept committee's rounds for collection seed 2021, keeping the
tolerance also where the data bracket the threshold, LiftAndDrop's 0.04 between a right row at
0.014 and a wrong one at 0.066 became 0.08, and ours' RodInBox success fell from 294 to 273 of 300.)
"""

from __future__ import annotations

import math

import numpy as np

from planner.constants import DMAX, TASK_MODELS

DMAX_MODES = ("data", "paper", "capped", "tested")
CAPPED_MODES = ("capped", "tested")  # the modes that exceed the tolerance only on enough accepted rows
# chance, at the precision target, of the wrong rows under the tolerance that `tested` needs to be
# shown before dmax goes below every validation row
DMAX_EVIDENCE_LEVEL = 0.05


def min_rows_above_tolerance(target: float) -> float:
    """Accepted rows needed before a `capped` dmax may exceed the tolerance: 1 / (1 - target)."""
    return math.inf if target >= 1 else math.ceil(1 / (1 - target) - 1e-9)


def chance_of_as_many_wrong(wrong: int, rows: int, target: float) -> float:
    """P(at least `wrong` of `rows` are wrong) for a precondition that is right with chance `target`
    (in (0, 1], as TrainConfig requires): the one-sided binomial tail, summed in logs so that
    thousands of rows cannot overflow it."""
    q = 1.0 - target
    if wrong <= 0:
        return 1.0
    if q <= 0:
        return 0.0
    log_terms = [math.lgamma(rows + 1) - math.lgamma(i + 1) - math.lgamma(rows - i + 1)
                 + i * math.log(q) + (rows - i) * math.log1p(-q) for i in range(wrong, rows + 1)]
    top = max(log_terms)
    return math.exp(top) * sum(math.exp(t - top) for t in log_terms)


def choose_dmax(pred: np.ndarray, deviation: np.ndarray, tol: float, target: float, mode: str = "data") -> float:
    """The threshold for one task's rows under `mode` (data, capped or tested: see the module
    docstring); needs at least one row."""
    pred = np.asarray(pred, dtype=np.float64).reshape(-1)
    right = np.asarray(deviation, dtype=np.float64).reshape(-1) < tol
    if pred.size == 0:
        raise ValueError("choose_dmax needs at least one row")
    order = np.argsort(pred, kind="stable")
    p, r = pred[order], right[order]
    precision = np.cumsum(r) / np.arange(1, len(p) + 1)
    ok = np.nonzero(precision >= target)[0]
    if ok.size == 0:  # the lowest-rated row is wrong: dmax below every row
        chosen = float(min(p[0], tol))
        if mode == "tested":
            under = p < tol
            if chance_of_as_many_wrong(int((~r[under]).sum()), int(under.sum()), target) >= DMAX_EVIDENCE_LEVEL:
                return float(tol)
        return chosen
    k = int(ok[-1])
    if k == len(p) - 1:
        return float(tol)
    chosen = float((p[k] + p[k + 1]) / 2)
    if mode in CAPPED_MODES and k + 1 < min_rows_above_tolerance(target):
        return min(chosen, float(tol))
    return chosen


def dmax_per_task(skill: str, tasks: np.ndarray, pred: np.ndarray, deviation: np.ndarray, mode: str,
                  precision: float) -> tuple[dict[str, float], dict[str, str]]:
    """dmax for every task of the rows that has one for the skill, and where each value came from."""
    out, source = {}, {}
    for task in sorted(DMAX):
        if skill not in DMAX[task]:
            continue
        mask = np.asarray(tasks) == task
        if mode == "paper":
            out[task], source[task] = float(DMAX[task][skill]), "paper (Table 5)"
        elif not mask.any():
            out[task], source[task] = float(DMAX[task][skill]), "paper (Table 5): no validation rows of this task"
        else:
            out[task] = choose_dmax(pred[mask], deviation[mask], DMAX[task][skill], precision, mode)
            limits = _limits(mode, precision)
            source[task] = f"data: precision >= {precision} on {int(mask.sum())} validation rows{limits}"
    return out, source


def _limits(mode: str, precision: float) -> str:
    """What a data-chosen mode asks before dmax leaves the tolerance, as a clause ("" for `data`)."""
    cap = ""
    if mode in CAPPED_MODES:
        cap = f", above the tolerance only on >= {min_rows_above_tolerance(precision)} accepted"
    if mode == "tested":
        cap += f", below every row only on wrong rows beyond chance (p < {DMAX_EVIDENCE_LEVEL})"
    return cap


def dmax_rule(mode: str, precision: float | None) -> str:
    """How a mode sets dmax, in words (the evaluation report's header)."""
    if mode == "paper":
        return "appendix Table 5"
    return f"chosen on validation data for precision {precision}{_limits(mode, precision)}"


def trusted_nowhere(skill: str, model: str, dmax: dict[str, float], tasks: np.ndarray, pred: np.ndarray) -> list[str]:
    """A warning for each task where the data set dmax below Table 5's and it accepts none of the
    task's validation rows: the row rated safest was wrong, so the planner never trusts the model there.
    At the paper's size (a handful of validation rows per task) one chance failure does that. The
    slowest model's preconditions are never asked (planner.search: the model of last resort)."""
    out = []
    for task, value in dmax.items():
        rows = pred[np.asarray(tasks) == task]
        table5 = DMAX[task][skill]
        if model != TASK_MODELS[task][0] and rows.size and value < table5 and not (rows < value).any():
            out.append(f"{task}: dmax {value:.3f} accepts none of its {rows.size} validation rows (the one rated "
                       f"safest was wrong), so the planner never trusts this model there; with few rows one chance "
                       f"failure does that (--dmax tested keeps Table 5's {table5} then, unless the rows under it hold more wrong "
                       f"ones than chance; --dmax paper keeps it always)")
    return out
