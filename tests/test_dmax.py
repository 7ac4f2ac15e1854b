"""dmax chosen from validation data (pipeline/train/dmax.py), on hand-worked rows."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from pipeline.train.dmax import (DMAX_EVIDENCE_LEVEL, chance_of_as_many_wrong, choose_dmax,
                                 dmax_per_task, min_rows_above_tolerance, trusted_nowhere)
from pipeline.train.config import TrainConfig
from planner import constants as C


def test_dmax_reaches_its_precision_target_on_a_constructed_dataset():
    rng = np.random.default_rng(0)
    # an MDE that ranks well but is biased low: predictions 0.5 x true deviation, plus noise
    true = rng.uniform(0.0, 0.1, 400)
    pred = 0.5 * true + rng.normal(0, 0.002, 400)
    tol = 0.03
    d = choose_dmax(pred, true, tol, 0.95)
    accepted = pred < d
    assert accepted.sum() > 50
    assert np.mean(true[accepted] < tol) >= 0.95
    # the paper's rule (dmax = tolerance) on this biased MDE trusts rows up to 6 cm: far below target
    paper = pred < tol
    assert np.mean(true[paper] < tol) < 0.7
    # as large as it can be: one more accepted row would break the target
    order = np.argsort(pred)
    k = int(accepted.sum())
    assert np.mean(true[order[:k + 1]] < tol) < 0.95


def test_dmax_edge_cases():
    # every row right: no reason to be stricter than the tolerance, none to be looser
    assert choose_dmax(np.array([0.01, 0.02]), np.array([0.0, 0.01]), 0.05, 0.95) == 0.05
    assert choose_dmax(np.array([0.01, 0.14]), np.array([0.0, 0.06]), 0.08, 0.95) == 0.08
    # a wrong row above right ones brackets the threshold: halfway, above the tolerance if need be
    assert choose_dmax(np.array([0.01, 0.03]), np.array([0.0, 0.2]), 0.05, 0.95) == pytest.approx(0.02)
    assert choose_dmax(np.array([0.036, 0.042, 0.045, 0.108, 0.115]), np.array([0.007, 0.012, 0.015, 0.088, 0.012]),
                       0.03, 0.95) == pytest.approx((0.045 + 0.108) / 2)
    # the lowest-predicted row already wrong: trust nothing that was seen, nor beyond the tolerance
    assert choose_dmax(np.array([0.01, 0.02]), np.array([0.2, 0.0]), 0.05, 0.95) == 0.01
    assert choose_dmax(np.array([0.28]), np.array([0.3]), 0.05, 0.95) == 0.05
    # a task without validation rows falls back on Table 5, and says so
    dmax, source = dmax_per_task("pick", np.array(["rod-in-box"]), np.array([0.0]), np.array([0.0]), "data", 0.95)
    assert dmax["rod-in-drawer"] == C.DMAX["rod-in-drawer"]["pick"] and "no validation rows" in source["rod-in-drawer"]
    paper, _ = dmax_per_task("pick", np.array(["rod-in-box"]), np.array([0.5]), np.array([0.5]), "paper", 0.95)
    assert paper == {t: C.DMAX[t]["pick"] for t in C.TASKS}


def test_capped_dmax_exceeds_the_tolerance_only_on_enough_accepted_rows():
    # round 2 of the paper recipe in rounds: two right rows, then a wrong one; data puts dmax halfway
    pred, dev = np.array([0.013, 0.077, 0.126]), np.array([0.01, 0.02, 0.2])
    assert choose_dmax(pred, dev, 0.08, 0.95) == pytest.approx((0.077 + 0.126) / 2)
    assert choose_dmax(pred, dev, 0.08, 0.95, mode="capped") == 0.08
    # below the tolerance the cap changes nothing
    assert choose_dmax(np.array([0.01, 0.03]), np.array([0.0, 0.2]), 0.05, 0.95, mode="capped") == pytest.approx(0.02)
    # n right rows, then wrong ones: 18 accepted (18/19 < 95 %) is capped, 20 (19 right + 1 wrong) is not
    for n, expect_cap in ((18, True), (19, False)):
        p = np.concatenate([np.linspace(0.04, 0.09, n), np.linspace(0.12, 0.16, 5)])
        d = np.concatenate([np.full(n, 0.01), np.full(5, 0.2)])
        data = choose_dmax(p, d, 0.03, 0.95)
        assert data == pytest.approx((0.09 + 0.12) / 2 if n == 18 else (0.12 + 0.13) / 2)
        assert choose_dmax(p, d, 0.03, 0.95, mode="capped") == (0.03 if expect_cap else data)
    assert min_rows_above_tolerance(0.95) == 20 and min_rows_above_tolerance(0.9) == 10
    assert min_rows_above_tolerance(1.0) == math.inf
    dmax, source = dmax_per_task("lift-and-drop", np.array(["rod-in-box"] * 3), pred, dev, "capped", 0.95)
    assert dmax["rod-in-box"] == 0.08 and ">= 20 accepted" in source["rod-in-box"]


# the paper recipe's RodInBox Pick with the pick-and-place model: the row rated safest went wrong
PAPER_PICK_PRED = np.array([0.0058, 0.0143, 0.0539, 0.1321])
PAPER_PICK_DEV = np.array([0.0862, 0.0123, 0.0067, 0.0151])


def test_tested_dmax_leaves_the_tolerance_only_on_evidence():
    # one wrong row is never evidence: data trusts nothing, tested keeps Table 5's value
    assert choose_dmax(PAPER_PICK_PRED, PAPER_PICK_DEV, 0.03, 0.95) == pytest.approx(0.0058)
    assert choose_dmax(PAPER_PICK_PRED, PAPER_PICK_DEV, 0.03, 0.95, mode="tested") == 0.03
    # two wrong among the rows under the tolerance: evidence among 7 (p = 0.044), not among 8 (p = 0.057)
    for n, lowered in ((7, True), (8, False)):
        p = np.linspace(0.001, 0.02, n)
        d = np.where(np.arange(n) < 2, 0.2, 0.01)  # the two rated safest are wrong
        data = choose_dmax(p, d, 0.03, 0.95)
        assert data == pytest.approx(0.001)
        assert choose_dmax(p, d, 0.03, 0.95, mode="tested") == (data if lowered else 0.03)
    # a model wrong on most rows, the safest among them too, is lowered at once to the data's choice
    p, d = np.array([0.005, 0.01, 0.015, 0.02]), np.array([0.2, 0.01, 0.3, 0.2])
    assert choose_dmax(p, d, 0.03, 0.95, mode="tested") == choose_dmax(p, d, 0.03, 0.95) == pytest.approx(0.005)
    # a threshold the data bracket (a right row below, a wrong one above) is kept, whatever the count: the
    # kept committee's seed 2021 RodInBox LiftAndDrop, whose 0.08 cost 21 successes of 300
    p, d = np.array([0.014, 0.066, 0.156]), np.array([0.01, 0.12, 0.15])
    assert choose_dmax(p, d, 0.08, 0.95, mode="tested") == choose_dmax(p, d, 0.08, 0.95) == pytest.approx(0.04)
    # above the tolerance tested is capped
    pred, dev = np.array([0.013, 0.077, 0.126]), np.array([0.01, 0.02, 0.2])
    assert choose_dmax(pred, dev, 0.08, 0.95, mode="tested") == 0.08
    # a row predicted at the tolerance is not one the tolerance accepts: one wrong row under it, not two
    assert choose_dmax(np.array([0.01, 0.03]), np.array([0.2, 0.2]), 0.03, 0.95, mode="tested") == 0.03
    assert choose_dmax(np.array([0.01, 0.0299]), np.array([0.2, 0.2]), 0.03, 0.95, mode="tested") == pytest.approx(0.01)
    # a precision target of 1 leaves no wrong row to chance
    assert choose_dmax(PAPER_PICK_PRED, PAPER_PICK_DEV, 0.03, 1.0, mode="tested") == pytest.approx(0.0058)
    dmax, source = dmax_per_task("pick", np.array(["rod-in-box"] * 4), PAPER_PICK_PRED, PAPER_PICK_DEV, "tested", 0.95)
    assert dmax["rod-in-box"] == 0.03 and "beyond chance" in source["rod-in-box"]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 40), st.integers(0, 40), st.floats(0.5, 1.0))
def test_chance_of_as_many_wrong_is_the_binomial_tail(wrong, extra, target):
    rows = wrong + extra
    q = 1 - target
    exact = sum(math.comb(rows, i) * q ** i * (1 - q) ** (rows - i) for i in range(wrong, rows + 1)) if wrong else 1.0
    assert chance_of_as_many_wrong(wrong, rows, target) == pytest.approx(exact, rel=1e-9, abs=1e-300)


def test_chance_of_as_many_wrong_does_not_overflow_on_many_rows():
    assert chance_of_as_many_wrong(0, 5, 1.0) == 1.0 and chance_of_as_many_wrong(1, 5, 1.0) == 0.0
    assert chance_of_as_many_wrong(60, 1000, 0.95) == pytest.approx(0.0867, abs=1e-4)
    assert chance_of_as_many_wrong(2000, 5000, 0.95) < DMAX_EVIDENCE_LEVEL


def test_a_deviation_at_the_tolerance_is_wrong():
    # the row at 0.05 is wrong, so it brackets the threshold from above
    assert choose_dmax(np.array([0.01, 0.03]), np.array([0.0, 0.05]), 0.05, 0.95) == pytest.approx(0.02)


@pytest.mark.parametrize("mode, precision", [("data", 0.95), ("paper", 1.0), ("capped", 1), ("tested", 0.95), ("data", 1e-9)])
def test_dmax_settings_accepted(mode, precision):
    TrainConfig(dmax=mode, dmax_precision=precision)


@pytest.mark.parametrize("mode, precision, word", [
    ("guess", 0.95, "unknown dmax mode"), ("Data", 0.95, "unknown dmax mode"),
    ("data", 0.0, "dmax_precision"), ("data", 1.0000001, "dmax_precision"), ("data", -0.5, "dmax_precision"),
    ("data", float("nan"), "dmax_precision"), ("data", float("inf"), "dmax_precision"),
    ("data", True, "dmax_precision"), ("data", "0.9", "dmax_precision"), ("data", 2, "dmax_precision"),
])
def test_dmax_settings_refused(mode, precision, word):
    with pytest.raises(ValidationError, match=word):
        TrainConfig(dmax=mode, dmax_precision=precision)


def test_a_dmax_that_accepts_no_validation_row_is_warned_of():
    tasks = np.array(["rod-in-box"] * 4 + ["rod-in-drawer"] * 2)
    pred = np.concatenate([PAPER_PICK_PRED, [0.01, 0.02]])
    dev = np.concatenate([PAPER_PICK_DEV, [0.01, 0.01]])
    dmax, _ = dmax_per_task("pick", tasks, pred, dev, "data", 0.95)
    assert dmax["rod-in-box"] == pytest.approx(0.0058)
    warned = trusted_nowhere("pick", "analytical-pick-place", dmax, tasks, pred)
    assert len(warned) == 1 and warned[0].startswith("rod-in-box: dmax 0.006 accepts none of its 4 validation rows")
    assert "Table 5's 0.03" in warned[0]
    # the simulator's preconditions are never asked (the model of last resort): nothing to warn of
    assert trusted_nowhere("pick", "simulator", dmax, tasks, pred) == []
    # one accepted row is enough not to warn; nor is a dmax at Table 5's value, which Table 5 would give
    # too; nor a task without validation rows
    assert trusted_nowhere("pick", "analytical-pick-place", {"rod-in-box": 0.0059}, tasks, pred) == []
    assert trusted_nowhere("pick", "analytical-pick-place", {"rod-in-box": 0.03}, tasks, pred + 0.1) == []
    assert trusted_nowhere("pick", "analytical-drawer", {"rod-in-drawer": 0.0}, tasks[:4], pred[:4]) == []
