"""MDEs trained per task (`train.per_task`): each task's rows train their own MDEs, in <task>/, and the
planner, the evaluation and the recipe find them there."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from pipeline.augment.config import AugmentConfig
from pipeline.augment.tables import build_tables
from pipeline.recipe import RecipeError, parse_recipe
from pipeline.train.trainer import TrainConfig, TrainError, pair_seed, train_all
from planner.mde import MDELoadError, MDESet, task_mdes_dir
from planner.errors import UserError
from planner.features import features
from test_train import FAR, synthetic_episode

PAIR = "pick__analytical-pick-place"
BOX, DRAWER = "rod-in-box", "rod-in-drawer"
WRONG = 0.10  # the drawer episodes' model is this wrong everywhere; the box episodes' only far from a rod
CONFIG = TrainConfig(max_epochs=150, per_task=True)


def drawer_episode(i: int):
    ep = synthetic_episode(1000 + i)
    for t in ep.transitions:
        t.predictions[0].predicted = t.state_after.copy()
        t.predictions[0].predicted[0] += WRONG
        t.predictions[0].deviation = WRONG
    ep.task = DRAWER
    return ep


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("per_task")
    episodes = [synthetic_episode(i) for i in range(30)] + [drawer_episode(i) for i in range(30)]
    build_tables(episodes, root / "DATA", AugmentConfig(seed=0, n_noise=2))
    return root / "DATA"


@pytest.fixture(scope="module")
def per_task(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("mdes") / "MDES"
    return out, train_all(data, out, seed=3, config=CONFIG, plots=False)


def near_far_rows(n: int = 200):
    """States with the gripper 1 cm (near) or 15 cm (far) from rod0, rod1 far away."""
    states = np.array([t.state_before for i in range(10) for t in synthetic_episode(500 + i).transitions])[:n]
    params = np.array([t.params for i in range(10) for t in synthetic_episode(500 + i).transitions])[:n]
    d = np.linalg.norm(states[:, 0:2] - states[:, 4:6], axis=1)
    near = d < FAR
    return states, params, near


def test_each_task_trains_its_own_mdes_on_its_own_rows(per_task):
    out, metrics = per_task
    assert sorted(metrics["pairs"]) == [f"{BOX}/{PAIR}", f"{DRAWER}/{PAIR}"]
    for task in (BOX, DRAWER):
        meta = json.loads((out / task / PAIR / "meta.json").read_text())
        assert meta["tasks"] == [task]
        assert metrics["pairs"][f"{task}/{PAIR}"]["seed"] == pair_seed(3, f"{task}/{PAIR}")
        assert list(metrics["pairs"][f"{task}/{PAIR}"]["dmax"]) == [task]  # only the task it was trained for
        here = json.loads((out / task / "metrics.json").read_text())
        assert here["task"] == task and list(here["pairs"]) == [PAIR]
        assert task_mdes_dir(out, task) == out / task
    assert not (out / PAIR).exists()


def test_a_task_mde_learns_its_task_not_the_other(per_task, data, tmp_path):
    out, _ = per_task
    states, params, near = near_far_rows()
    box = MDESet.load(out, BOX, complete=False).get("pick", "analytical-pick-place")
    drawer = MDESet.load(out, DRAWER, complete=False).get("pick", "analytical-pick-place")
    x = features(states, params)
    # box: right near a rod, wrong far from it; drawer: wrong everywhere
    assert np.median(box.predict(x[near])) < 0.03 and np.median(box.predict(x[~near])) > 0.07
    assert np.median(drawer.predict(x[near])) > 0.07 and np.median(drawer.predict(x[~near])) > 0.07
    # pooled, the drawer rows pull the box near-rod predictions up (the same rows, one network)
    pooled = train_all(data, tmp_path / "pooled", seed=3, config=replace(CONFIG, per_task=False), plots=False)
    assert list(pooled["pairs"]) == [PAIR]
    both = MDESet.load(tmp_path / "pooled", BOX, complete=False).get("pick", "analytical-pick-place")
    assert np.median(both.predict(x[near])) > np.median(box.predict(x[near])) + 0.02


def test_one_layout_per_mde_directory(per_task, data, tmp_path):
    out, _ = per_task
    with pytest.raises(TrainError, match="trained per task"):
        train_all(data, out, seed=3, config=replace(CONFIG, per_task=False, max_epochs=2), plots=False)
    pooled = tmp_path / "pooled"
    train_all(data, pooled, seed=3, config=replace(CONFIG, per_task=False, max_epochs=2), plots=False)
    with pytest.raises(TrainError, match="pooled over the tasks"):
        train_all(data, pooled, seed=3, config=replace(CONFIG, max_epochs=2), plots=False)
    assert task_mdes_dir(pooled, BOX) == pooled


def test_a_task_without_its_own_mdes_is_refused_in_one_line(data, tmp_path):
    out = tmp_path / "MDES"
    train_all(data, out, seed=3, config=replace(CONFIG, max_epochs=2), plots=False)
    import shutil

    shutil.rmtree(out / DRAWER)
    with pytest.raises(MDELoadError, match=f"trained per task for {BOX} only, not {DRAWER}") as e:
        MDESet.load(out, DRAWER, complete=False)
    assert "\n" not in str(e.value)
    (out / DRAWER).symlink_to(out / BOX)
    with pytest.raises(MDELoadError, match="symbolic link"):
        MDESet.load(out, DRAWER, complete=False)


def test_recipe_key_per_task():
    assert parse_recipe({"train": {"per_task": True}}, "r.toml").train.per_task is True
    assert parse_recipe({}, "r.toml").train.per_task is False
    with pytest.raises(RecipeError, match="field 'train.per_task': Input should be a valid boolean"):
        parse_recipe({"train": {"per_task": "yes"}}, "r.toml")


def test_evaluation_reads_the_task_dir_and_resumes_on_its_own_mdes(tmp_path, monkeypatch):
    import shutil

    from pipeline.evaluate import runner
    from planner.mde import MDESet
    from test_results import fake_eval

    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    per_task = tmp_path / "PER_TASK"
    shutil.copytree(req.mdes_dir, per_task / BOX)
    req = runner.EvalRequest(BOX, per_task, 3, tmp_path / "EVAL", methods=("ours",), seed=4)
    runner.evaluate(req)
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    assert info["tasks"][BOX]["mdes_digest"] == runner.mdes_digest(MDESet.load(per_task, BOX)) \
        == runner.mdes_digest(MDESet.load(tmp_path / "MDES", BOX))
    # another task's MDEs beside it do not change this task's identity: the resume runs nothing
    shutil.copytree(per_task / BOX, per_task / DRAWER)
    ran.clear()
    runner.evaluate(runner.EvalRequest(BOX, per_task, 3, tmp_path / "EVAL", methods=("ours",), seed=4))
    assert ran == []
    # but other MDEs of this task do
    meta_path = per_task / BOX / "pick__simulator" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["scaler"]["target"]["mean"] = [0.5]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(UserError, match="other MDEs"):
        runner.evaluate(runner.EvalRequest(BOX, per_task, 3, tmp_path / "EVAL", methods=("ours",), seed=4))


def test_the_command_trains_per_task_and_refuses_to_mix_layouts(data, tmp_path, monkeypatch, capsys):
    from cli_helpers import assert_one_line, run_cli

    monkeypatch.setenv("COLUMNS", "200")  # the summary table on one line per MDE
    out = tmp_path / "MDES"
    code, text = run_cli(monkeypatch, capsys, "train", str(data), "--out", str(out), "--per-task",
                         "--max-epochs", "2", "--quiet")
    assert code == 0, text
    assert f"{BOX}/{PAIR}" in text and f"{DRAWER}/{PAIR}" in text  # the summary table names each MDE
    assert (out / BOX / PAIR / "meta.json").is_file() and (out / DRAWER / PAIR / "meta.json").is_file()
    code, text = run_cli(monkeypatch, capsys, "train", str(data), "--out", str(out), "--pooled",
                         "--max-epochs", "2", "--quiet")
    assert_one_line(code, text, 2, str(out), "trained per task")


def test_the_progress_line_of_a_pair_without_test_rows():
    # a task too small for a test episode of its own leaves its pair without test metrics
    from pipeline.commands.train import progress_text

    assert progress_text("rod-in-box/pick__simulator", {"test_mae_cm": None}) == "rod-in-box/pick__simulator: test MAE - cm"
    assert progress_text("pick__simulator", {"test_mae_cm": 1.234}) == "pick__simulator: test MAE 1.23 cm"


def test_train_prints_each_pairs_warnings_after_its_table(capsys):
    from pipeline.commands.train import print_metrics

    row = {"n_train": 5, "n_val": 4, "n_test": 1, "epochs_run": 3, "best_epoch": 2, "test_mae_cm": 1.0,
           "frac_under_2cm": 1.0, "precision": None, "recall": None, "dmax": {"rod-in-box": 0.006}}
    print_metrics({"pairs": {"pick__simulator": {**row, "warnings": ["rod-in-box: dmax 0.006 accepts none"]},
                             "pick__analytical-pick-place": {**row, "warnings": []}}}, "MDEs")
    out = capsys.readouterr().out
    assert "warning: pick__simulator: rod-in-box: dmax 0.006 accepts none" in out
    assert out.count("warning:") == 1


def test_the_summary_of_an_mde_made_elsewhere_shows_dashes_for_what_its_meta_leaves_out(capsys, monkeypatch):
    # meta.json's metrics may hold only what a reader uses (planner/mde_meta.py::PairMetrics)
    from pipeline.commands.train import print_metrics

    monkeypatch.setenv("COLUMNS", "200")  # one line per row

    print_metrics({"pairs": {"pick__simulator": {"dmax": {"rod-in-box": 0.006}, "warnings": []}}}, "MDEs")
    out = capsys.readouterr().out
    assert "None" not in out
    row = next(line for line in out.splitlines() if "pick__simulator" in line)
    assert [cell.strip() for cell in row.split("│")[1:-1]] == [
        "pick__simulator", "-/-/-", "- (-)", "-", "-", "-", "-", "0.006"]  # dmax box: the one task it has


def test_a_narrow_terminal_folds_the_figures_but_never_a_pairs_name_nor_a_warning(capsys, monkeypatch):
    from pipeline.commands.train import print_metrics

    monkeypatch.setenv("COLUMNS", "60")
    name = "rod-in-drawer/lift-and-drop__analytical-pick-place"
    warning = "rod-in-drawer: dmax 0.006 accepts none of the 40 validation rows; collect more episodes"
    row = {"n_train": 500, "n_val": 40, "n_test": 60, "epochs_run": 300, "best_epoch": 280, "test_mae_cm": 1.25,
           "frac_under_2cm": 0.9, "precision": 0.95, "recall": 0.5, "dmax": {"rod-in-drawer": 0.006}}
    print_metrics({"pairs": {name: {**row, "warnings": [warning]}, "rod-in-box/pick__simulator": {**row, "warnings": []}}},
                  "MDEs")
    lines = capsys.readouterr().out.splitlines()
    rows = [line for line in lines if line.startswith("│")]
    assert any(name in row for row in rows) and any("rod-in-box/pick__simulator" in row for row in rows)
    assert f"warning: {name}: {warning}" in lines


def test_each_task_has_its_dmax_column_and_a_row_fits_120_columns(capsys, monkeypatch):
    from pipeline.commands.train import print_metrics

    monkeypatch.setenv("COLUMNS", "120")
    row = {"n_train": 1092, "n_val": 8, "n_test": 10, "epochs_run": 300, "best_epoch": 280, "test_mae_cm": 1.25,
           "frac_under_2cm": 0.125, "precision": 0.95, "recall": 0.5, "warnings": []}
    print_metrics({"pairs": {"lift-and-drop__analytical-pick-place": {**row, "dmax": {"rod-in-box": 0.08, "rod-in-drawer": 0.05}},
                             "open-drawer__simulator": {**row, "dmax": {"rod-in-drawer": 0.06}}}}, "MDEs")
    lines = capsys.readouterr().out.splitlines()
    header = [" ".join(" ".join(cell).split()) for cell in zip(*(line.split("┃")[1:-1] for line in lines
                                                                   if line.startswith("┃")))]
    assert header[-2:] == ["dmax box", "dmax drawer"]
    cells = {r[0]: r[1:] for r in ([c.strip() for c in line.split("│")[1:-1]] for line in lines if line.startswith("│"))}
    assert cells == {"lift-and-drop__analytical-pick-place": ["1092/8/10", "300 (280)", "1.25", "0.125", "0.95", "0.5",
                                                              "0.080", "0.050"],
                     "open-drawer__simulator": ["1092/8/10", "300 (280)", "1.25", "0.125", "0.95", "0.5", "-", "0.060"]}
