"""The asymmetric regression loss and the error measures reported per MDE.

Underestimating a deviation is the dangerous error (the planner then trusts a
model where it is wrong), so it costs c1 = 3 against c2 = 1 for overestimates.
"""

from __future__ import annotations

import numpy as np
import torch

from planner.constants import LOSS_C1_UNDER, LOSS_C2_OVER

UNDER_MARGIN = 0.02  # frac_under_2cm counts true - pred > 2 cm


def asymmetric_loss(pred: torch.Tensor, target: torch.Tensor, c1: float = LOSS_C1_UNDER, c2: float = LOSS_C2_OVER) -> torch.Tensor:
    """c1 * mean(relu(y - yhat)^2) + c2 * mean(relu(yhat - y)^2)."""
    pred = pred.reshape(-1)
    target = target.reshape(-1)
    return c1 * torch.relu(target - pred).square().mean() + c2 * torch.relu(pred - target).square().mean()


def asymmetric_loss_np(pred: np.ndarray, target: np.ndarray, c1: float = LOSS_C1_UNDER, c2: float = LOSS_C2_OVER) -> float:
    pred = np.asarray(pred, dtype=np.float64).reshape(-1)
    target = np.asarray(target, dtype=np.float64).reshape(-1)
    if pred.size == 0:
        return float("nan")
    return float(c1 * np.mean(np.maximum(target - pred, 0) ** 2) + c2 * np.mean(np.maximum(pred - target, 0) ** 2))


def largest_trusted_risk(dmax: float, y_right: float, y_wrong: float,
                         c1: float = LOSS_C1_UNDER, c2: float = LOSS_C2_OVER) -> float:
    """The largest chance of being wrong that a perfectly learned MDE still puts under `dmax`.

    The loss is minimised by the c1 / (c1 + c2) expectile of the deviation's distribution (0.75 for
    3 and 1); an MDE sees the state and parameters, not the world's physics, so for a step that is
    wrong (deviation y_wrong) with chance p and right (y_right) otherwise, it learns that expectile,
    which reaches dmax only at this p."""
    tau = c1 / (c1 + c2)
    below, above = (1 - tau) * (dmax - y_right), tau * (y_wrong - dmax)
    return below / (above + below)


def _ratio(num: int, den: int) -> float | None:
    return None if den == 0 else num / den


def error_metrics(pred: np.ndarray, true: np.ndarray, dmax: np.ndarray, tol: np.ndarray | None = None,
                  c1: float = LOSS_C1_UNDER, c2: float = LOSS_C2_OVER) -> dict:
    """Test metrics in original units (metres in, cm / fractions out).

    Precision / recall are of the precondition "pred < dmax" against "true < tol" (the task's
    tolerance; dmax itself when not given), with per-row values (rows whose task has no dmax for
    the skill are NaN and left out).
    Undefined ratios (no positives) are None, not 0, so a summary cannot mistake them for failures.
    """
    pred = np.asarray(pred, dtype=np.float64).reshape(-1)
    true = np.asarray(true, dtype=np.float64).reshape(-1)
    dmax = np.asarray(dmax, dtype=np.float64).reshape(-1)
    tol = dmax if tol is None else np.asarray(tol, dtype=np.float64).reshape(-1)
    n = int(pred.size)
    if n == 0:
        return {"n": 0, "test_mae_cm": None, "test_asym_loss": None, "frac_under_2cm": None,
                "precision": None, "recall": None, "n_precondition": 0, "max_under_cm": None}
    err = true - pred
    ok = np.isfinite(dmax) & np.isfinite(tol)
    pred_ok = pred[ok] < dmax[ok]
    true_ok = true[ok] < tol[ok]
    tp = int(np.sum(pred_ok & true_ok))
    return {
        "n": n,
        "test_mae_cm": float(np.mean(np.abs(err)) * 100.0),
        "test_asym_loss": asymmetric_loss_np(pred, true, c1, c2),
        "frac_under_2cm": float(np.mean(err > UNDER_MARGIN)),
        "precision": _ratio(tp, int(pred_ok.sum())),
        "recall": _ratio(tp, int(true_ok.sum())),
        "n_precondition": int(ok.sum()),
        "max_under_cm": float(np.max(err) * 100.0),
    }
