"""The commands' success paths, run as the console script runs them (in-process), on the small
reproduction's real runs, data and MDEs: exit 0 and the files and figures each command promises."""

from __future__ import annotations

import json

import pytest
from cli_helpers import run_cli

from pipeline.augment.tables import read_dataset
from pipeline.runs.manifest import read_manifest
from pipeline.runs.trials import read_trials

TASK = "rod-in-box"


@pytest.fixture(scope="module")
def small(small_reproduction):
    return small_reproduction[1]


def test_augment_rebuilds_the_same_dataset(small, tmp_path, monkeypatch, capsys):
    runs = [str(small / "runs" / t) for t in ("rod-in-box", "rod-in-drawer")]
    code, text = run_cli(monkeypatch, capsys, "augment", *runs, "--out", str(tmp_path / "D"), "--recipe", "small")
    assert code == 0, text
    # the same episodes, recipe and seed: the same dataset, table for table (augmentation is seeded)
    assert read_dataset(tmp_path / "D")["content_hash"] == read_dataset(small / "data")["content_hash"]


def test_train_writes_an_mde_that_loads(small, tmp_path, monkeypatch, capsys):
    from planner.mde import MDE

    code, text = run_cli(monkeypatch, capsys, "train", str(small / "data"), "--out", str(tmp_path / "M"),
                         "--pairs", "pick__simulator", "--max-epochs", "3", "--quiet")
    assert code == 0, text
    metrics = json.loads((tmp_path / "M" / "metrics.json").read_text())
    assert set(metrics["pairs"]) == {"pick__simulator"} and metrics["pairs"]["pick__simulator"]["epochs_run"] <= 3
    mde = MDE.load(tmp_path / "M" / "pick__simulator")
    assert (mde.skill, mde.model) == ("pick", "simulator")


def test_plan_with_mdes_reports_a_plan_as_json(small, monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "plan", "--task", TASK, "--seed", "3", "--method", "ours",
                         "--mdes", str(small / "mdes"), "--max-expansions", "200", "--json")
    assert code == 0, text
    out = json.loads(text)
    assert (out["task"], out["seed"], out["method"]) == (TASK, 3, "ours")
    assert out["plan_found"] and [s["skill"] for s in out["executed"]] == ["pick", "lift-and-drop"]
    assert isinstance(out["goal_reached"], bool)


def test_world_run_executes_the_reference_plan(monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "world", "run", "--task", TASK, "--seed", "0", "--json")
    assert code == 0, text
    out = json.loads(text)
    assert [s["skill"] for s in out["skills"]] == ["pick", "lift-and-drop"]
    assert all(s["terminated"] for s in out["skills"]) and out["goal_reached"] is True


def test_eval_writes_trials_results_and_report(small, tmp_path, monkeypatch, capsys):
    out = tmp_path / "E"
    code, text = run_cli(monkeypatch, capsys, "eval", "--task", TASK, "--mdes", str(small / "mdes"), "--trials", "1",
                         "--methods", "ours", "--out", str(out), "--quiet")
    assert code == 0, text
    trials = read_trials(out)
    assert [(t["task"], t["method"]) for t in trials] == [(TASK, "ours")]
    results = json.loads((out / "results.json").read_text())
    assert results[TASK]["ours"]["trials"] == 1
    assert "| ours |" in (out / "report.md").read_text()


def test_collect_with_mdes_plans_with_ours(small, tmp_path, monkeypatch, capsys):
    from pipeline.recipe import DATASETS_DIR

    recipe = tmp_path / "ours.toml"  # the small recipe with a rotation of ours alone
    text = (DATASETS_DIR / "small.toml").read_text()
    start = text.index("methods = {")
    recipe.write_text(text[:start] + 'methods = ["ours"]' + text[text.index("\n", start):])
    run = tmp_path / "R"
    code, out = run_cli(monkeypatch, capsys, "collect", "--task", TASK, "--episodes", "1", "--mdes",
                        str(small / "mdes"), "--out", str(run), "--recipe", str(recipe), "--quiet")
    assert code == 0, out
    entries, bad = read_manifest(run)
    assert bad == 0 and len(entries) == 1
    assert entries[0]["planner"] == "ours" and entries[0]["n_transitions"] >= 1
