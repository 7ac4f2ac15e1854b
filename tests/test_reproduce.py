"""End to end: the small reproduction (collect, augment, train, eval on both tasks) with real outcomes,
then each command's success path as the console script runs it (in-process) on the reproduction's real
runs, data and MDEs: exit 0 and the files and figures each command promises. (One module, so that a
parallel test run computes the reproduction once.)"""

import json
import math

import numpy as np
import pytest
from cli_helpers import assert_one_line, run_cli
from run_helpers import snapshot

from pipeline.augment.tables import load_table, read_dataset
from pipeline.train.loss import asymmetric_loss_np
from pipeline.doctor import diagnose
from pipeline.reproduce import reproduce
from pipeline.runs.manifest import read_manifest
from pipeline.runs.trials import read_trials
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


def test_rerun_resumes_without_recollecting(small, job_workers):
    recipe, out, _ = small
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.mcap")}
    trials_before = (out / "eval" / "trials.jsonl").read_text()
    said: list[str] = []
    result = reproduce(recipe, out, workers=job_workers, say=said.append)
    after = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.mcap")}
    assert before == after
    assert all(not s.new for s in result.collected.values())
    assert {m for m in said if "collected earlier" in m} == {
        f"collect {t}: all {n} collected earlier" for t, n in recipe.collect.episodes.items()}
    assert (out / "eval" / "trials.jsonl").read_text() == trials_before


# --------------------------------------------------------------------------- commands on its outputs

TASK = "rod-in-box"


@pytest.fixture(scope="module")
def small_out(small):
    return small[1]


def test_augment_rebuilds_the_same_dataset(small_out, tmp_path, monkeypatch, capsys):
    runs = [str(small_out / "runs" / t) for t in ("rod-in-box", "rod-in-drawer")]
    code, text = run_cli(monkeypatch, capsys, "augment", *runs, "--out", str(tmp_path / "D"), "--recipe", "small")
    assert code == 0, text
    # the same episodes, recipe and seed: the same dataset, table for table (augmentation is seeded)
    assert read_dataset(tmp_path / "D")["content_hash"] == read_dataset(small_out / "data")["content_hash"]
    # into the reproduction's own data: one task's runs, or the defaults instead of the recipe, are refused
    before = snapshot(small_out / "data")
    for args in ([runs[0], "--recipe", "small"], runs):
        code, text = run_cli(monkeypatch, capsys, "augment", *args, "--out", str(small_out / "data"), "--quiet")
        assert_one_line(code, text, 2, f"{small_out / 'data'} holds a dataset ", "choose another --out, or delete")
    assert snapshot(small_out / "data") == before


def test_train_writes_an_mde_that_loads(small_out, tmp_path, monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "train", str(small_out / "data"), "--out", str(tmp_path / "M"),
                         "--pairs", "pick__simulator", "--max-epochs", "3", "--quiet")
    assert code == 0, text
    metrics = json.loads((tmp_path / "M" / "metrics.json").read_text())
    assert set(metrics["pairs"]) == {"pick__simulator"} and metrics["pairs"]["pick__simulator"]["epochs_run"] <= 3
    mde = MDE.load(tmp_path / "M" / "pick__simulator")
    assert (mde.skill, mde.model) == ("pick", "simulator")


def test_plan_with_mdes_reports_a_plan_as_json(small_out, monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "plan", "--task", TASK, "--seed", "3", "--method", "ours",
                         "--mdes", str(small_out / "mdes"), "--max-expansions", "200", "--json")
    assert code == 0, text
    out = json.loads(text)
    assert (out["task"], out["seed"], out["method"]) == (TASK, 3, "ours")
    assert out["plan_found"] and [s["skill"] for s in out["executed"]] == ["pick", "lift-and-drop"]
    assert isinstance(out["goal_reached"], bool)


def test_a_plan_of_ours_without_mdes_says_every_precondition_is_true(monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "plan", "--task", TASK, "--seed", "3", "--max-expansions", "50")
    assert code == 0, text
    assert f"plan: {TASK}, seed 3, ours (no --mdes: every precondition true)" in text


def test_world_run_executes_the_reference_plan(monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "world", "run", "--task", TASK, "--seed", "0", "--json")
    assert code == 0, text
    out = json.loads(text)
    assert [s["skill"] for s in out["skills"]] == ["pick", "lift-and-drop"]
    assert all(s["terminated"] for s in out["skills"]) and out["goal_reached"] is True


def test_eval_writes_trials_results_and_report(small_out, tmp_path, monkeypatch, capsys):
    out = tmp_path / "E"
    code, text = run_cli(monkeypatch, capsys, "eval", "--task", TASK, "--mdes", str(small_out / "mdes"), "--trials", "1",
                         "--methods", "ours", "--out", str(out), "--quiet")
    assert code == 0, text
    trials = read_trials(out)
    assert [(t["task"], t["method"]) for t in trials] == [(TASK, "ours")]
    results = json.loads((out / "results.json").read_text())
    assert results[TASK]["ours"]["trials"] == 1
    assert "| ours |" in (out / "report.md").read_text()


def test_collect_with_mdes_plans_with_ours(small_out, tmp_path, monkeypatch, capsys):
    from pipeline.recipe import DATASETS_DIR

    recipe = tmp_path / "ours.toml"  # the small recipe with a rotation of ours alone
    text = (DATASETS_DIR / "small.toml").read_text()
    start = text.index("methods = {")
    recipe.write_text(text[:start] + 'methods = ["ours"]' + text[text.index("\n", start):])
    run = tmp_path / "R"
    code, out = run_cli(monkeypatch, capsys, "collect", "--task", TASK, "--episodes", "1", "--mdes",
                        str(small_out / "mdes"), "--out", str(run), "--recipe", str(recipe), "--quiet")
    assert code == 0, out
    entries, bad = read_manifest(run)
    assert bad == 0 and len(entries) == 1
    assert entries[0]["planner"] == "ours" and entries[0]["n_transitions"] >= 1


def test_learning_curve_on_the_reproductions_runs_ends_at_the_reproduction(small, tmp_path, monkeypatch, capsys):
    """The curve's last point trains on every episode, so with the recipe's seeds its MDEs and ours'
    trials are the reproduction's own; the first point trains on the first half of each run."""
    import shutil

    from pipeline.curve import curve_points

    recipe, out, _ = small
    lc = tmp_path / "LC"
    shutil.copytree(out / "runs", lc / "runs")  # collected: the curve resumes after its collection
    code, text = run_cli(monkeypatch, capsys, "learning-curve", "--recipe", "small", "--out", str(lc),
                         "--fractions", "0.5,1", "--quiet")
    assert code == 0, text
    points = json.loads((lc / "curve.json").read_text())["points"]
    n = recipe.collect.episodes
    assert [(p["fraction"], p["task"], p["episodes"]) for p in points] == [
        (f, t, {k: round(f * v) for k, v in n.items()}) for f in (0.5, 1.0) for t in ("rod-in-box", "rod-in-drawer")]
    last = {p["task"]: p for p in points if p["fraction"] == 1.0}
    full = curve_points(recipe, [1.0])[0].name
    assert read_dataset(lc / full / "data")["content_hash"] == read_dataset(out / "data")["content_hash"]
    results = json.loads((out / "eval" / "results.json").read_text())
    for task, p in last.items():
        assert (p["trials"], p["successes"]) == (results[task]["ours"]["trials"], results[task]["ours"]["successes"])
    assert (lc / "curve.png").stat().st_size > 0
