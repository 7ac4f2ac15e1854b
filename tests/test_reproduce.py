"""End to end: the small reproduction (collect, augment, train, eval on both tasks) with real outcomes."""

import json
import math
import os

import numpy as np
import pytest

from pipeline.augment.tables import load_table
from pipeline.train.loss import asymmetric_loss_np
from pipeline.doctor import diagnose
from pipeline.reproduce import reproduce
from planner.constants import LOSS_C1_UNDER, LOSS_C2_OVER
from planner.features import feature_names
from planner.mde import MDE

MAE_BOUND_CM = 5.0  # every MDE's test MAE must be finite and under this


@pytest.fixture(scope="module")
def small(small_reproduction):
    return small_reproduction


def test_every_stage_wrote_its_files(small):
    recipe, out, result = small
    for task in recipe.collect.episodes:
        run = out / "runs" / task
        assert (run / "manifest.jsonl").is_file() and (run / "run.json").is_file()
        lines = (run / "manifest.jsonl").read_text().splitlines()
        assert len(lines) == recipe.collect.episodes[task]
        report = diagnose(run)
        assert not report.errors, report.errors
    assert (out / "data" / "dataset.json").is_file()
    assert list((out / "data" / "tables").glob("*.parquet"))
    assert (out / "mdes" / "metrics.json").is_file()
    for name in ("trials.jsonl", "results.json", "report.md"):
        assert (out / "eval" / name).is_file()
    for plot in ("success.png", "planning_time.png", "model_use.png"):
        assert (out / "eval" / "plots" / plot).stat().st_size > 1000


def best_constant(y: np.ndarray, c1: float = LOSS_C1_UNDER, c2: float = LOSS_C2_OVER) -> float:
    """The constant c minimising c1 mean((y - c)+^2) + c2 mean((c - y)+^2): the fixed point of
    c = sum(w y) / sum(w), w = c1 where y > c else c2 (an expectile; the mean when c1 = c2)."""
    c = float(np.mean(y))
    for _ in range(100):
        w = np.where(y > c, c1, c2)
        c = float(np.sum(w * y) / np.sum(w))
    return c


def test_mdes_learn_something(small):
    """Every MDE is finite and within the bound on its test rows, and together they beat the constant
    predictors a network that learned nothing would match: the train mean (MAE) and the best constant
    under the training loss. The small recipe leaves only 1-2 test rows per pair, too few to compare
    per pair, so the comparison is pooled over every pair's training rows (where the MDE must at least
    have fitted something)."""
    _, out, _ = small
    metrics = json.loads((out / "mdes" / "metrics.json").read_text())["pairs"]
    assert len(metrics) == 9  # 2 skills x 2 models (box) and 3 x 3 (drawer), shared pairs merged
    sums = np.zeros(4)  # MDE abs error, train-mean abs error, MDE asymmetric loss, best constant's
    n_rows = 0
    per_pair = {}
    for pair, m in metrics.items():
        assert math.isfinite(m["test_mae_cm"]) and m["test_mae_cm"] < MAE_BOUND_CM, (pair, m["test_mae_cm"])
        skill = pair.split("__")[0]
        table = load_table(out / "data", pair)
        train = table[table["split"] == "train"]
        assert len(train) == m["n_train"] > 0, pair
        y = train["deviation"].to_numpy()
        pred = MDE.load(out / "mdes" / pair).predict(train[list(feature_names(skill))].to_numpy())
        row = np.array([np.abs(y - pred).sum(), np.abs(y - y.mean()).sum(),
                        len(y) * asymmetric_loss_np(pred, y), len(y) * asymmetric_loss_np(np.full(len(y), best_constant(y)), y)])
        sums += row
        n_rows += len(y)
        per_pair[pair] = np.round(row / len(y) * [100, 100, 1e4, 1e4], 3).tolist()
    mae, mean_mae, loss, const_loss = sums / n_rows
    detail = f"per pair [MAE cm, train-mean MAE cm, loss 1e-4, best-constant loss 1e-4]: {per_pair}"
    assert mae < mean_mae, detail
    assert loss < const_loss, detail


def test_ours_against_the_baselines(small):
    recipe, out, _ = small
    results = json.loads((out / "eval" / "results.json").read_text())
    ours_wins = sum(results[t]["ours"]["successes"] for t in results)
    analytical_wins = sum(results[t]["analytical-only"]["successes"] for t in results)
    assert ours_wins >= analytical_wins
    for task, per in results.items():
        assert per["ours"]["seeds"] == per["simulator-only"]["seeds"]  # the same held-out starts
        assert per["ours"]["planning_time_s"]["median"] < per["simulator-only"]["planning_time_s"]["median"]
        assert per["ours"]["trials"] == recipe.eval.trials
    # the analytical pick-and-place model never opens the drawer: no plan without the other models
    assert results["rod-in-drawer"]["analytical-only"]["plan_found"] == 0
    assert results["rod-in-drawer"]["ours"]["plan_found"] >= recipe.eval.trials - 1


def test_rerun_resumes_without_recollecting(small):
    recipe, out, _ = small
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.mcap")}
    trials_before = (out / "eval" / "trials.jsonl").read_text()
    result = reproduce(recipe, out, workers=min(2, os.cpu_count() or 1))
    after = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.mcap")}
    assert before == after
    assert all(not s.new for s in result.collected.values())
    assert (out / "eval" / "trials.jsonl").read_text() == trials_before
