"""benchmarks/collection_seeds.py: the seed sweep's arguments and the `pipe` commands it runs, whose
paths must be the ones `pipe reproduce --rounds K --one-shot` writes (pipeline.rounds.RoundsPlan)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # as when a script runs
import collection_seeds as cs  # noqa: E402
from arguments import seed_list  # noqa: E402


@pytest.mark.parametrize("text, seeds", [("2025-2028,2031", (2025, 2026, 2027, 2028, 2031)), (" 3 ", (3,)),
                                         ("0", (0,)), ("5-5,1", (5, 1))])
def test_a_seed_list_takes_seeds_and_ranges_in_the_order_given(text, seeds):
    assert seed_list(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "1-", "-1", "3-1", "1,1", "1-3,2", "1.5", "2,,3"])
def test_a_seed_list_refuses_what_is_not_seeds_or_names_one_twice(text):
    with pytest.raises(argparse.ArgumentTypeError):
        seed_list(text)


def _sweep(tmp_path, **given) -> cs.Sweep:
    args = dict(recipe="paper-rounds-committee-kept", rounds=None, seeds=(7, 3), between_trials=4, trials=300,
                training_seeds=None, eval_seed=None, workers=2, work=tmp_path)
    return cs._sweep(argparse.ArgumentParser(), argparse.Namespace(**{**args, **given}))


def test_each_seed_is_reproduced_then_both_final_collections_trained_and_evaluated_on_the_same_trials(tmp_path):
    sweep = _sweep(tmp_path)
    home = tmp_path / "seed-7"
    steps = cs.seed_commands(sweep, 7)
    assert steps[0] == ["reproduce", "--recipe", "paper-rounds-committee-kept", "--seed", "7", "--rounds", "3",
                        "--one-shot", "--trials", "4", "--workers", "2", "--out", str(home), "--quiet"]
    assert [s[:2] for s in steps[1:]] == [
        ["train", str(home / "ONE_SHOT" / "size_2" / "data")], ["eval", "--task"], ["eval", "--task"],
        ["train", str(home / "ROUND_2" / "data")], ["eval", "--task"], ["eval", "--task"]]
    for train in (steps[1], steps[4]):  # the recipe's seed (2021) trains both, pooled, dmax tested
        assert train[train.index("--seed") + 1] == "2021" and "--pooled" in train
        assert train[train.index("--dmax") + 1] == "tested"
    evals = [s for s in steps if s[0] == "eval"]
    assert [(s[s.index("--task") + 1], s[s.index("--out") + 1]) for s in evals] == [
        (task, str(home / f"final-{side}-train2021" / f"eval-{task}")) for side in ("one-shot", "rounds")
        for task in ("rod-in-box", "rod-in-drawer")]
    assert [s[s.index("--mdes") + 1] for s in evals] == [
        str(home / f"final-{side}-train2021" / "mdes") for side in ("one-shot", "rounds") for _ in range(2)]
    for s in evals:  # the same held-out trials on both sides
        assert (s[s.index("--seed") + 1], s[s.index("--trials") + 1], s[s.index("--methods") + 1]) == (
            "2021", "300", "ours")


def test_the_comparison_pairs_each_seeds_one_shot_with_its_rounds_in_the_seeds_order(tmp_path):
    sweep = _sweep(tmp_path, rounds=2, training_seeds=(5,), eval_seed=6)
    assert cs.compare_command(sweep, "rod-in-box") == ["compare", *(
        str(tmp_path / f"seed-{s}" / f"final-{side}-train5" / "eval-rod-in-box") for s in (7, 3)
        for side in ("one-shot", "rounds"))]
    assert sweep.final_data(3, "rounds") == tmp_path / "seed-3" / "ROUND_1" / "data"
    train, evaluate = cs.seed_commands(sweep, 3)[1:3]
    assert train[train.index("--seed") + 1] == "5" and evaluate[evaluate.index("--seed") + 1] == "6"


def test_each_training_seed_trains_both_collections_again_and_makes_a_pair_of_its_own(tmp_path):
    sweep = _sweep(tmp_path, training_seeds=(2022, 5))
    steps = cs.seed_commands(sweep, 3)
    trains = [s for s in steps if s[0] == "train"]
    assert [(s[1], s[s.index("--seed") + 1], s[s.index("--out") + 1]) for s in trains] == [
        (str(sweep.final_data(3, side)), str(t), str(tmp_path / "seed-3" / f"final-{side}-train{t}" / "mdes"))
        for t in (2022, 5) for side in ("one-shot", "rounds")]
    assert len([s for s in steps if s[0] == "reproduce"]) == 1  # the episodes are collected once
    pairs = cs.compare_command(sweep, "rod-in-drawer")[1:]
    assert pairs == [str(tmp_path / f"seed-{s}" / f"final-{side}-train{t}" / "eval-rod-in-drawer")
                     for s in (7, 3) for t in (2022, 5) for side in ("one-shot", "rounds")]


def test_the_comparison_adds_the_pairs_earlier_calls_finished_in_the_work_folder(tmp_path):
    sweep = _sweep(tmp_path, seeds=(7,), training_seeds=(5,))

    def finish(seed, training_seed, sides=cs.SIDES, task="rod-in-drawer"):
        for side in sides:
            done = sweep.final_eval(seed, side, training_seed, task)
            done.mkdir(parents=True)
            (done / "results.json").write_text("{}")

    finish(2, 5)
    finish(2, 1)
    finish(7, 5)  # this call's pair, listed once, first
    finish(1, 5, sides=("one-shot",))  # rounds' evaluation unfinished: no pair
    finish(4, 5, task="rod-in-box")  # the other task's
    (tmp_path / "seed-x" / "final-one-shot-train5").mkdir(parents=True)  # not a name the sweep writes
    pairs = cs.compare_command(sweep, "rod-in-drawer")[1:]
    assert pairs == [str(sweep.final_eval(s, side, t, "rod-in-drawer"))
                     for s, t in ((7, 5), (2, 1), (2, 5)) for side in ("one-shot", "rounds")]


@pytest.mark.parametrize("given, words", [({"recipe": "small"}, "collects in one round"),
                                          ({"recipe": "small", "rounds": 9}, "cannot split 8 episodes"),
                                          ({"recipe": "nosuch"}, "not found")])
def test_a_sweep_that_cannot_run_is_refused_before_any_step(tmp_path, capsys, given, words):
    with pytest.raises(SystemExit) as exc:
        _sweep(tmp_path, **given)
    assert exc.value.code == 2 and words in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
