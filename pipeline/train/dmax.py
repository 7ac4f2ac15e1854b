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
"""

from __future__ import annotations

import math

import numpy as np

from planner.constants import DMAX, TASK_MODELS
from planner.errors import UserError
from planner.schema import is_number

DMAX_MODES = ("data", "paper", "capped")


def check_dmax_settings(mode: str, precision: float) -> None:
    if mode not in DMAX_MODES:
        raise UserError(f"unknown dmax mode {mode!r}; choose one of {', '.join(DMAX_MODES)}")
    if not is_number(precision, 0, 1) or precision == 0:
        raise UserError(f"dmax precision target must be in (0, 1], got {precision!r}")


def min_rows_above_tolerance(target: float) -> float:
    """Accepted rows needed before a `capped` dmax may exceed the tolerance: 1 / (1 - target)."""
    return math.inf if target >= 1 else math.ceil(1 / (1 - target) - 1e-9)


def choose_dmax(pred: np.ndarray, deviation: np.ndarray, tol: float, target: float, capped: bool = False) -> float:
    """The threshold for one task's rows (see the module docstring); needs at least one row."""
    pred = np.asarray(pred, dtype=np.float64).reshape(-1)
    right = np.asarray(deviation, dtype=np.float64).reshape(-1) < tol
    if pred.size == 0:
        raise ValueError("choose_dmax needs at least one row")
    order = np.argsort(pred, kind="stable")
    p, r = pred[order], right[order]
    precision = np.cumsum(r) / np.arange(1, len(p) + 1)
    ok = np.nonzero(precision >= target)[0]
    if ok.size == 0:
        return float(min(p[0], tol))
    k = int(ok[-1])
    if k == len(p) - 1:
        return float(tol)
    chosen = float((p[k] + p[k + 1]) / 2)
    if capped and k + 1 < min_rows_above_tolerance(target):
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
            out[task] = choose_dmax(pred[mask], deviation[mask], DMAX[task][skill], precision, mode == "capped")
            cap = f", above the tolerance only on >= {min_rows_above_tolerance(precision)} accepted" if mode == "capped" else ""
            source[task] = f"data: precision >= {precision} on {int(mask.sum())} validation rows{cap}"
    return out, source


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
                       f"failure does that (--dmax paper keeps Table 5's {table5})")
    return out
