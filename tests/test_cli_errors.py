"""Bad input to the stages: one line on stderr, exit code 2, no traceback."""

import json
import shutil

import numpy as np
import pytest
from cli_helpers import assert_one_line, assert_user_error, pipe, run_cli

from planner.records import ModelPrediction, Transition


def test_world_run_bad_input():
    assert_user_error(pipe("world", "run", "--task", "rod-in-sock", "--seed", "1"), "rod-in-sock")
    assert_user_error(pipe("world", "run", "--task", "rod-in-box", "--seed", "one"), "--seed")


def test_plan_bad_method_and_mde_dirs(tmp_path):
    assert_user_error(pipe("plan", "--task", "rod-in-box", "--seed", "1", "--method", "psychic"), "psychic")
    missing = tmp_path / "nope"
    assert_user_error(pipe("plan", "--task", "rod-in-box", "--seed", "1", "--mdes", missing), "nope")


@pytest.fixture(scope="module")
def tiny_mdes(tmp_path_factory):
    """MDEs trained on a handful of synthetic RodInBox transitions (fast, enough to load)."""
    from pipeline.augment.source import EpisodeTransitions
    from pipeline.augment.config import AugmentConfig
    from pipeline.augment.tables import build_tables
    from pipeline.train.trainer import TrainConfig, train_all

    root = tmp_path_factory.mktemp("mdes")
    rng = np.random.default_rng(0)
    eps = []
    for e in range(6):
        trs = []
        for i, skill in enumerate(("pick", "lift-and-drop")):
            s = np.concatenate([[0.4, 0, 0.25, 0], [0.5, 0.12, 0.0115, 0], [0.3, 0.15, 0.0115, 0], [0.07, 0, 0, 0]])
            s = s + rng.normal(0, 0.01, 16)
            a = np.array([0.5, 0.12, 0.0115, 1.5])
            preds = [ModelPrediction(m, s, float(rng.uniform(0, 0.05)), 0.0)
                     for m in ("simulator", "analytical-pick-place")]
            trs.append(Transition(i, skill, a, s, s, True, 1.0, 0.0, 1.0, preds))
        eps.append(EpisodeTransitions(f"ep{e}", "rod-in-box", trs))
    build_tables(eps, root / "data", AugmentConfig(seed=0, n_noise=1))
    train_all(root / "data", root / "mdes", seed=0, config=TrainConfig(max_epochs=2), plots=False)
    return root / "mdes"


def test_train_patience_0_means_0_and_negative_epochs_are_refused(tiny_mdes, tmp_path):
    data = tiny_mdes.parent / "data"
    res = pipe("train", data, "--out", tmp_path / "m", "--patience", "0", "--max-epochs", "50", "--quiet",
               "--pairs", "pick__simulator")
    assert res.returncode == 0, res.stderr
    metrics = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert metrics["hyperparameters"]["patience"] == 0 and metrics["hyperparameters"]["max_epochs"] == 50
    pair = metrics["pairs"]["pick__simulator"]
    # patience 0: training stops at the first epoch that does not improve on the best
    assert pair["epochs_run"] == pair["best_epoch"] + 1 or pair["epochs_run"] == 50
    assert_user_error(pipe("train", data, "--out", tmp_path / "n", "--max-epochs", "-1"), "--max-epochs")
    # a precision target the paper's dmax (Table 5) would ignore
    assert_user_error(pipe("train", data, "--out", tmp_path / "n", "--dmax", "paper", "--dmax-precision", "0.5"),
                      "--dmax-precision", "Table 5", "--dmax data, capped or tested")
    assert not (tmp_path / "n").exists()


def test_recipe_config_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[train]\npatience = -3\n')
    assert_user_error(pipe("reproduce", "--recipe", bad, "--out", tmp_path / "r"), "field 'train.patience'", "greater than or equal to 0")
    bad.write_text('[augment]\nseed = 3\n')
    assert_user_error(pipe("reproduce", "--recipe", bad, "--out", tmp_path / "r"), "[augment]", "seed")


def test_eval_refuses_mdes_of_another_task(tiny_mdes, tmp_path):
    res = pipe("eval", "--task", "rod-in-drawer", "--mdes", tiny_mdes, "--trials", "1", "--out", tmp_path / "ev")
    assert_user_error(res, "rod-in-drawer")
    assert not (tmp_path / "ev").exists()


def test_eval_refuses_other_schema_version(tiny_mdes, tmp_path):
    bad = tmp_path / "mdes"
    shutil.copytree(tiny_mdes, bad)
    meta_path = next(bad.glob("*/meta.json"))
    meta = json.loads(meta_path.read_text())
    meta["schema_version"] = 99
    meta_path.write_text(json.dumps(meta))
    assert_user_error(pipe("eval", "--task", "rod-in-box", "--mdes", bad, "--trials", "1", "--out", tmp_path / "ev"),
                      "schema")


def test_eval_bad_method_and_trials(tiny_mdes, tmp_path):
    out = tmp_path / "ev"
    assert_user_error(pipe("eval", "--task", "rod-in-box", "--mdes", tiny_mdes, "--trials", "1", "--out", out,
                           "--methods", "psychic"), "psychic")
    assert_user_error(pipe("eval", "--task", "rod-in-box", "--mdes", tiny_mdes, "--trials", "0", "--out", out),
                      "trials")
    assert not out.exists()


def test_augment_empty_or_missing_run(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_user_error(pipe("augment", empty, "--out", tmp_path / "data"), "empty")
    assert_user_error(pipe("augment", tmp_path / "missing", "--out", tmp_path / "data"), "missing")
    assert not (tmp_path / "data").exists()


def test_train_missing_pair_and_missing_data(tiny_mdes, tmp_path):
    data = tiny_mdes.parent / "data"
    assert_user_error(pipe("train", data, "--out", tmp_path / "m", "--pairs", "open-drawer__simulator"),
                      "open-drawer__simulator")
    assert_user_error(pipe("train", tmp_path / "nodata", "--out", tmp_path / "m"), "nodata")


def test_reproduce_unknown_recipe(tmp_path):
    assert_user_error(pipe("reproduce", "--recipe", "enormous", "--out", tmp_path / "r"), "enormous")
    bad = tmp_path / "bad.toml"
    bad.write_text("[collect]\nepisodes = { rod-in-box = 0 }\n")
    assert_user_error(pipe("reproduce", "--recipe", bad, "--out", tmp_path / "r"), "episodes")


def test_world_run_bad_skill_and_parameters():
    assert_user_error(pipe("world", "run", "--task", "rod-in-box", "--seed", "0", "--skill", "jump", "--params", "1,2"),
                      "jump")
    assert_user_error(pipe("world", "run", "--task", "rod-in-box", "--seed", "0", "--skill", "pick",
                           "--params", "0.9,0.1,0.01,0"), "workspace")
    assert_user_error(pipe("world", "run", "--task", "rod-in-box", "--seed", "0", "--skill", "open-drawer",
                           "--params", "0.41,0.13,0.055,1.57,-0.02"), "open-drawer")


def test_a_command_stopped_at_its_door_prints_its_error_alone(tmp_path):
    """The progress display starts with the first piece of work, so nothing (not even an empty line)
    goes to stdout before a door's error: for augment, every run is verified before its bar starts."""
    from test_door import make_run

    changed = make_run(tmp_path / "changed", 2)
    with (changed / "episodes" / "episode_000001.mcap").open("ab") as f:
        f.write(b"x")
    for args, word in ((("view", tmp_path / "nope"), "nope"),
                       (("export-bag", tmp_path / "nope", "--out", tmp_path / "bag"), "nope"),
                       (("augment", changed, "--out", tmp_path / "data"), "episode_000001.mcap: sha256 differs")):
        res = pipe(*args)
        assert_user_error(res, word)
        assert res.stdout == "", (args, res.stdout)
    assert not (tmp_path / "data").exists()


def test_options_that_would_be_ignored_are_refused(tmp_path):
    assert_user_error(pipe("reproduce", "--one-shot", "--out", tmp_path / "r"), "--one-shot", "--rounds")
    assert_user_error(pipe("collect", "--task", "rod-in-box", "--episodes", "1", "--out", tmp_path / "c",
                           "--ray-address", "10.0.0.2:6379"), "--ray-address", "--executor ray")
    assert not (tmp_path / "r").exists() and not (tmp_path / "c").exists()


@pytest.mark.parametrize("marker, command", [
    ("trials.jsonl", ["collect", "--task", "rod-in-box", "--episodes", "1"]),
    ("run.json", ["eval", "--task", "rod-in-box", "--mdes", "mdes", "--trials", "1"]),
    ("manifest.jsonl", ["augment", "somerun"]),
    ("dataset.json", ["train", "data"]),
    ("metrics.json", ["import-bag", "robot.bag", "--mapping", "map.toml", "--append"]),
    ("episodes", ["eval", "--task", "rod-in-box", "--mdes", "mdes", "--trials", "1"]),
])
def test_a_stage_never_writes_into_another_stages_directory(tmp_path, monkeypatch, capsys, marker, command):
    other = tmp_path / "other"
    other.mkdir()
    (other / marker).mkdir() if marker == "episodes" else (other / marker).write_text("{}\n")
    before = sorted(p.name for p in other.iterdir())
    code, text = run_cli(monkeypatch, capsys, *command, "--out", str(other))
    assert_one_line(code, text, 2, "--out", marker, "choose another --out")
    assert sorted(p.name for p in other.iterdir()) == before


READ_RUN = {  # every command that reads a run directory, with what else it needs
    "inspect": (),
    "doctor": (),
    "augment": ("--out", "{tmp}/data"),
    "export-bag": ("--out", "{tmp}/bag"),
}


@pytest.mark.parametrize("command", list(READ_RUN))
def test_a_command_reading_a_run_says_what_the_path_is_instead(command, tmp_path, monkeypatch, capsys):
    """One door for a run directory: each command names a missing path, a file, a reproduction's output
    (listing its runs) and another stage's directory alike, in one line, before any work starts."""
    repro = tmp_path / "repro"
    for task in ("rod-in-box", "rod-in-drawer"):
        (repro / "runs" / task).mkdir(parents=True)
        (repro / "runs" / task / "manifest.jsonl").write_text("")
    evaluation = tmp_path / "eval"
    evaluation.mkdir()
    (evaluation / "trials.jsonl").write_text("")
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    rest = [a.format(tmp=tmp_path) for a in READ_RUN[command]]
    cases = {
        tmp_path / "nope": ("does not exist", "pipe collect --out"),
        a_file: ("neither a run directory nor an .mcap",) if command == "inspect" else  # it reads episode files too
                ("is a file, not a run directory",),
        repro: ("is not a run directory", f"its runs: {repro / 'runs' / 'rod-in-box'}, {repro / 'runs' / 'rod-in-drawer'}"),
        evaluation: ("is not a run directory", "it is an evaluation directory (trials.jsonl), not a run: "
                     "`pipe compare` and `pipe view` read it"),
    }
    for path, words in cases.items():
        code, text = run_cli(monkeypatch, capsys, command, str(path), *rest)
        assert_one_line(code, text, 2, str(path), *words)
    assert not (tmp_path / "data").exists() and not (tmp_path / "bag").exists()


def test_train_compare_and_plan_point_from_a_reproduction_to_its_dataset_evaluations_and_mdes(tmp_path, monkeypatch, capsys):
    repro = tmp_path / "repro"
    for marker in ("runs/rod-in-box/run.json", "data/dataset.json", "eval/trials.jsonl",
                   "ROUND_1/eval/trials.jsonl", "mdes/pick__simulator/meta.json", "ROUND_1/mdes/pick__simulator/meta.json"):
        (repro / marker).parent.mkdir(parents=True, exist_ok=True)
        (repro / marker).write_text("")
    run = repro / "runs" / "rod-in-box"
    cases = [
        (["train", str(repro), "--out", str(tmp_path / "M")], f"; its datasets: {repro / 'data'}"),
        (["train", str(run), "--out", str(tmp_path / "M")], "; it is a run directory (run.json), not a dataset: "
                                                             "`pipe inspect`, `doctor`, `view`, `augment`"),
        (["compare", str(repro), str(repro / "eval")],
         f"; its evaluations: {repro / 'ROUND_1' / 'eval'}, {repro / 'eval'}"),
        (["compare", str(repro / "data"), str(repro / "eval")],
         "; it is a dataset directory (dataset.json), not an evaluation: `pipe train` reads it"),
        (["plan", "--task", "rod-in-box", "--seed", "1", "--mdes", str(repro)],
         f"; its MDE directories: {repro / 'ROUND_1' / 'mdes'}, {repro / 'mdes'}"),
    ]
    for args, words in cases:
        code, text = run_cli(monkeypatch, capsys, *args)
        assert_one_line(code, text, 2, words)
    assert not (tmp_path / "M").exists()
