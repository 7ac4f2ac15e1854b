"""The asymmetric loss, the largest risk it still trusts, and the error measures of a trained MDE."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.train.loss import asymmetric_loss, asymmetric_loss_np, error_metrics, largest_trusted_risk
from planner.constants import LOSS_C1_UNDER, LOSS_C2_OVER



def test_asymmetric_loss_weights_underestimates():
    y = torch.tensor([1.0, 1.0])
    under = asymmetric_loss(torch.tensor([0.5, 1.0]), y)  # predicted too low by 0.5 once
    over = asymmetric_loss(torch.tensor([1.5, 1.0]), y)
    assert under.item() == pytest.approx(3.0 * 0.25 / 2)
    assert over.item() == pytest.approx(1.0 * 0.25 / 2)
    assert asymmetric_loss_np([0.5, 1.0], [1.0, 1.0]) == pytest.approx(under.item())


@pytest.mark.parametrize("dmax, y_right, y_wrong", [(0.08, 0.019, 0.155), (0.03, 0.005, 0.12), (0.05, 0.0, 0.2)])
def test_the_largest_trusted_risk_puts_the_losss_best_constant_at_dmax(dmax, y_right, y_wrong):
    """With a step wrong at the largest trusted risk p*, the constant that minimises the loss over
    its outcomes is dmax: below p* it is under dmax (trusted), above it over."""
    p = largest_trusted_risk(dmax, y_right, y_wrong)
    grid = np.linspace(0.0, 0.25, 250001)

    def best_constant(risk: float) -> float:
        loss = (risk * (LOSS_C1_UNDER * np.maximum(y_wrong - grid, 0) ** 2 + LOSS_C2_OVER * np.maximum(grid - y_wrong, 0) ** 2)
                + (1 - risk) * (LOSS_C1_UNDER * np.maximum(y_right - grid, 0) ** 2 + LOSS_C2_OVER * np.maximum(grid - y_right, 0) ** 2))
        return float(grid[np.argmin(loss)])

    assert 0 < p < 1
    assert best_constant(p) == pytest.approx(dmax, abs=2e-6)
    assert best_constant(0.9 * p) < dmax < best_constant(1.1 * p)


def test_error_metrics_precision_recall_with_row_dmax():
    true = np.array([0.01, 0.01, 0.05, 0.05, 0.05])
    pred = np.array([0.01, 0.05, 0.01, 0.05, 0.04])
    dmax = np.array([0.03, 0.03, 0.03, 0.03, 0.08])  # last row from a task with a looser dmax
    m = error_metrics(pred, true, dmax)
    # pred < dmax: rows 0, 2, 4; true < dmax: rows 0, 1, 4
    assert m["precision"] == pytest.approx(2 / 3) and m["recall"] == pytest.approx(2 / 3)
    assert m["frac_under_2cm"] == pytest.approx(1 / 5)  # row 2: true - pred = 4 cm
    assert m["test_mae_cm"] == pytest.approx(np.mean(np.abs(true - pred)) * 100)
    assert error_metrics(np.array([0.5]), np.array([0.5]), np.array([0.03]))["precision"] is None


def test_the_numpy_loss_is_the_torch_loss_on_both_sides():
    pred, target = [0.5, 1.5, 1.0, 0.2], [1.0, 1.0, 1.0, 0.6]  # two under, one over, one exact
    expected = (LOSS_C1_UNDER * (0.5 ** 2 + 0.4 ** 2) + LOSS_C2_OVER * 0.5 ** 2) / 4
    assert asymmetric_loss_np(pred, target) == pytest.approx(expected)
    assert asymmetric_loss(torch.tensor(pred), torch.tensor(target)).item() == pytest.approx(expected)
    assert asymmetric_loss_np([0.3], [0.1]) == pytest.approx(LOSS_C2_OVER * 0.2 ** 2)  # one row is a mean too
    assert np.isnan(asymmetric_loss_np([], []))


def test_error_metrics_thresholds_are_strict_and_tolerances_per_row():
    # pred == dmax is not accepted, true == tol is not right, an under-estimate of exactly 2 cm is not counted
    m = error_metrics(np.array([0.03, 0.0, 0.01]), np.array([0.01, 0.02, 0.05]), np.array([0.03, 0.03, 0.03]),
                      tol=np.array([0.05, 0.05, 0.05]))
    # accepted: rows 1, 2; right (true < 0.05): rows 0, 1
    assert m["precision"] == pytest.approx(1 / 2) and m["recall"] == pytest.approx(1 / 2)
    assert m["frac_under_2cm"] == pytest.approx(1 / 3)  # row 2 (4 cm); row 1 is exactly 2 cm
    assert m["max_under_cm"] == pytest.approx(4.0) and m["n"] == 3 and m["n_precondition"] == 3
    assert error_metrics(np.array([0.05]), np.array([0.05]), np.array([0.03]), tol=np.array([0.05]))["recall"] is None
    one = error_metrics(np.array([0.01]), np.array([0.01]), np.array([0.03]))
    assert one["n"] == 1 and one["precision"] == 1.0 and one["test_mae_cm"] == pytest.approx(0.0)
    assert error_metrics(np.array([]), np.array([]), np.array([])) == {
        "n": 0, "test_mae_cm": None, "test_asym_loss": None, "frac_under_2cm": None,
        "precision": None, "recall": None, "n_precondition": 0, "max_under_cm": None}
