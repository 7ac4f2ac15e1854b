"""End to end: the small reproduction (collect, augment, train, eval on both tasks) with real outcomes."""

import json
import math

import numpy as np
import pytest

from pipeline.augment.tables import load_table
from pipeline.doctor import diagnose
from pipeline.recipe import load_recipe
from pipeline.reproduce import reproduce

MAE_BOUND_CM = 5.0  # every MDE's test MAE must be finite and under this


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    recipe = load_recipe("small")
    result = reproduce(recipe, out, show_progress=False)
    return recipe, out, result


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


def test_mdes_learn_something(small):
    _, out, _ = small
    metrics = json.loads((out / "mdes" / "metrics.json").read_text())["pairs"]
    assert len(metrics) == 9  # 2 skills x 2 models (box) and 3 x 3 (drawer), shared pairs merged
    worse = {}
    for pair, m in metrics.items():
        assert math.isfinite(m["test_mae_cm"]) and m["test_mae_cm"] < MAE_BOUND_CM, (pair, m["test_mae_cm"])
        # the MDE must beat the constant predictor "training mean" on the same test rows
        table = load_table(out / "data", pair)
        train = table.loc[table["split"] == "train", "deviation"].to_numpy()
        test = table.loc[table["split"] == "test", "deviation"].to_numpy()
        assert len(test) == m["n_test"] > 0, pair
        baseline_cm = float(np.mean(np.abs(test - train.mean())) * 100)
        if not m["test_mae_cm"] < baseline_cm:
            worse[pair] = (round(m["test_mae_cm"], 3), round(baseline_cm, 3))
    assert not worse, f"MDE test MAE (cm) not below the train-mean predictor's: {worse}"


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
    result = reproduce(recipe, out, show_progress=False)
    after = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.mcap")}
    assert before == after
    assert all(not s.new for s in result.collected.values())
    assert (out / "eval" / "trials.jsonl").read_text() == trials_before
