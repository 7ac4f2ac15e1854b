"""`pipe eval` resumes an evaluation directory only with the MDEs and settings its trials were made with
(recorded in eval.json before the first trial); anything else is one line, exit 2."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest
from cli_helpers import run_cli
from run_helpers import snapshot
from test_door import one_line_exit_2
from test_results import fake_eval, trial

from pipeline.evaluate import runner
from pipeline.runs.trials import TRIALS, held_out_seed
from planner.constants import SCHEMA_VERSION
from planner.errors import UserError
from planner.mde import MDESet


def eval_args(req, *extra: str) -> list[str]:
    return ["eval", "--task", req.task, "--mdes", str(req.mdes_dir), "--trials", str(req.trials), "--out",
            str(req.out), "--methods", "ours", "--methods", "simulator-only", "--seed", str(req.seed), "--quiet",
            *extra]


def _other_mdes(req, tmp_path):
    other = tmp_path / "OTHER"
    shutil.copytree(req.mdes_dir, other)
    meta_path = other / "pick__simulator" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["scaler"]["target"]["mean"] = [0.5]  # another MDE: every prediction changes
    meta_path.write_text(json.dumps(meta))
    return other


def test_eval_records_its_identity_before_the_first_trial(tmp_path, monkeypatch):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    seen = []
    fake = runner.run_trial
    monkeypatch.setattr(runner, "run_trial", lambda s: seen.append((req.out / runner.EVAL_INFO).is_file()) or fake(s))
    runner.evaluate(req)
    assert seen and all(seen)
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    assert info["tasks"][req.task]["mdes_digest"] == runner.mdes_digest(MDESet.load(req.mdes_dir, req.task))


def test_eval_resume_with_other_mdes_is_refused_with_one_line(tmp_path, monkeypatch, capsys):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    code, text = run_cli(monkeypatch, capsys, *eval_args(req))
    assert code == 0, text
    before = (req.out / TRIALS).read_text()
    other = _other_mdes(req, tmp_path)
    ran.clear()
    code, text = run_cli(monkeypatch, capsys, *eval_args(req, "--mdes", str(other)))
    one_line_exit_2(code, text, "other MDEs", "choose another --out", TRIALS)
    assert ran == [] and (req.out / TRIALS).read_text() == before


def test_eval_resume_with_other_planner_settings_is_refused(tmp_path, monkeypatch, capsys):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    assert run_cli(monkeypatch, capsys, *eval_args(req))[0] == 0
    code, text = run_cli(monkeypatch, capsys, *eval_args(req, "--timeout", "7"))
    one_line_exit_2(code, text, "other planner settings", "choose another --out")


def test_eval_resume_with_the_same_mdes_runs_only_missing_trials(tmp_path, monkeypatch):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    lines = (req.out / TRIALS).read_text().splitlines()
    (req.out / TRIALS).write_text("\n".join(lines[:4]) + "\n")
    copy = tmp_path / "COPY"  # the same MDEs in another directory are the same MDEs
    shutil.copytree(req.mdes_dir, copy)
    req = dataclasses.replace(req, mdes_dir=copy)
    ran.clear()
    runner.evaluate(req)
    assert len(ran) == 2


def test_eval_into_a_dir_whose_trials_were_deleted_starts_afresh(tmp_path, monkeypatch):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    (req.out / TRIALS).unlink()
    req = dataclasses.replace(req, mdes_dir=_other_mdes(req, tmp_path))
    ran.clear()
    runner.evaluate(req)
    assert len(ran) == 6
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    assert info["tasks"][req.task]["mdes_digest"] == runner.mdes_digest(MDESet.load(req.mdes_dir, req.task))


def test_a_damaged_eval_json_is_refused_with_one_line(tmp_path, monkeypatch):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    (req.out / runner.EVAL_INFO).write_text(json.dumps({"schema_version": 1, "tasks": {req.task: {"seed": -4}}}))
    with pytest.raises(UserError) as e:
        runner.evaluate(req)
    assert "\n" not in str(e.value) and "eval.json" in str(e.value) and "seed" in str(e.value)


def test_an_eval_json_task_with_a_key_a_resume_does_not_compare_is_refused(tmp_path, monkeypatch):
    """A resume compares exactly the recorded identity; a key beside it would make it differ in nothing."""
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    info["tasks"][req.task]["note"] = "rerun with the new MDEs"
    (req.out / runner.EVAL_INFO).write_text(json.dumps(info))
    with pytest.raises(UserError, match=r"eval.json: field 'tasks.rod-in-box.note': unknown key"):
        runner.evaluate(req)


def test_every_reader_of_an_evaluation_refuses_another_schema_version(tmp_path, monkeypatch, capsys):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    (req.out / runner.EVAL_INFO).write_text(json.dumps({**info, "schema_version": SCHEMA_VERSION + 98}))
    trials_before = (req.out / TRIALS).read_bytes()
    with pytest.raises(UserError, match="schema version") as e:
        runner.evaluate(req)  # a resume never appends to another version's trials
    assert "\n" not in str(e.value) and (req.out / TRIALS).read_bytes() == trials_before
    capsys.readouterr()  # what the evaluation printed
    for command in (["compare", str(req.out), str(req.out)], ["view", str(req.out), "--save", str(tmp_path / "v.rrd")]):
        code, text = run_cli(monkeypatch, capsys, *command)
        one_line_exit_2(code, text, "eval.json", "schema version")


def test_retrained_identical_mdes_resume(tmp_path, monkeypatch):
    # a retraining on the same data gives the same weights; only its timings in meta.json change
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    meta_path = req.mdes_dir / "pick__simulator" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "metrics": {"train_time_s": 1.25}}))
    ran.clear()
    runner.evaluate(req)
    assert ran == []


# --- the finished trials a resume keeps: this evaluation's held-out trials, recorded in eval.json --


def _edit_line(path, n: int, **changes) -> None:
    """Line n (from 1) of trials.jsonl with `changes`; a value None drops the key."""
    lines = path.read_text().splitlines()
    t = json.loads(lines[n - 1])
    t.update(changes)
    lines[n - 1] = json.dumps({k: v for k, v in t.items() if v is not None})
    path.write_text("\n".join(lines) + "\n")


def test_trials_without_their_eval_json_are_refused_and_nothing_is_touched(tmp_path, monkeypatch, capsys):
    """Which MDEs and settings made them is unknown: a resume would record its own as theirs."""
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    (req.out / runner.EVAL_INFO).unlink()
    with (req.out / TRIALS).open("a") as f:
        f.write('{"task": "rod-in-box", "meth')  # a line cut by a crash: dropped only by a resume that runs
    before = snapshot(req.out)
    ran.clear()
    code, text = run_cli(monkeypatch, capsys, *eval_args(req, "--timeout", "7"))
    one_line_exit_2(code, text, str(req.out / TRIALS), "without the eval.json", "restore", "move")
    assert ran == [] and snapshot(req.out) == before


@pytest.mark.parametrize(("changes", "words"), [
    ({"seed": 12345}, ("trial 0", "seed 12345", "held-out")),  # another start than trial 0's
    ({"trial": 999}, ("trial 999", "held-out")),  # trial 0's start, named another trial
    ({"trial": 1}, ("trial 1", "held-out")),
    ({"trial": None}, ("no trial index",)),  # cannot be told which held-out start it is
])
def test_a_trial_line_that_is_not_its_trial_s_held_out_start_is_refused(tmp_path, monkeypatch, capsys,
                                                                        changes, words):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    _edit_line(req.out / TRIALS, 1, **changes)
    before = snapshot(req.out)
    ran.clear()
    code, text = run_cli(monkeypatch, capsys, *eval_args(req))
    one_line_exit_2(code, text, f"{req.out / TRIALS} line 1", *words)
    assert ran == [] and snapshot(req.out) == before
    code, text = run_cli(monkeypatch, capsys, "compare", str(req.out), str(req.out))  # every reader refuses it
    one_line_exit_2(code, text, f"{TRIALS} line 1", *words)


def test_a_trial_of_a_task_eval_json_does_not_record_is_refused(tmp_path, monkeypatch, capsys):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    drawer = trial("rod-in-drawer", "ours", held_out_seed(req.seed, "rod-in-drawer", 0), True, 1.0)
    with (req.out / TRIALS).open("a") as f:
        f.write(json.dumps(dict(drawer, trial=0)) + "\n")
    before = snapshot(req.out)
    ran.clear()
    code, text = run_cli(monkeypatch, capsys, *eval_args(req))
    one_line_exit_2(code, text, f"{TRIALS} line 7", "rod-in-drawer", "eval.json")
    assert ran == [] and snapshot(req.out) == before


def test_a_resume_keeps_the_held_out_trials_of_other_methods_tasks_and_trial_counts(tmp_path, monkeypatch):
    """eval.json records per task the MDEs, settings and base seed, not the methods or the trial count:
    finished trials of methods or trials not asked for now are this evaluation's too and stay, and
    results.json counts every trial of the directory."""
    req, ran, seeds = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    info["tasks"]["rod-in-drawer"] = info["tasks"][req.task]  # another task evaluated into the same directory
    (req.out / runner.EVAL_INFO).write_text(json.dumps(info))
    drawer = trial("rod-in-drawer", "ours", held_out_seed(req.seed, "rod-in-drawer", 5), True, 1.0)
    with (req.out / TRIALS).open("a") as f:
        f.write(json.dumps(dict(drawer, trial=5)) + "\n")
    ran.clear()
    res = runner.evaluate(dataclasses.replace(req, trials=2, methods=("ours",)))  # fewer trials, one method
    assert ran == []
    assert res[req.task]["ours"]["trials"] == res[req.task]["simulator-only"]["trials"] == 3
    assert res["rod-in-drawer"]["ours"]["trials"] == 1
    assert "; trials per method and task: 1 to 3 (the directory keeps every trial run into it, more for some " \
           "methods or tasks); " in (req.out / "report.md").read_text()  # the counts of the tables, not --trials 2
    res = runner.evaluate(dataclasses.replace(req, trials=4))  # more trials: only the new ones run
    assert ran == [("ours", 3), ("simulator-only", 3)]
    assert res[req.task]["ours"]["seeds"] == sorted(seeds + [held_out_seed(req.seed, req.task, 3)])


# --------------------------------------------------------------------------- the baselines without MDEs


def _baselines_alone(req):
    return dataclasses.replace(req, mdes_dir=None, methods=("simulator-only", "analytical-only"))


def test_the_baselines_alone_are_evaluated_without_mdes(tmp_path, monkeypatch):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    specs = []
    fake = runner.run_trial
    monkeypatch.setattr(runner, "run_trial", lambda s: specs.append(s) or fake(s))
    req = _baselines_alone(req)
    assert req.mde_set is None
    results = runner.evaluate(req)
    assert sorted(ran) == sorted((m, i) for m in req.methods for i in range(3))
    assert {s.mdes_dir for s in specs} == {None}
    assert set(results[req.task]) == set(req.methods)
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    assert info["tasks"][req.task]["mdes_digest"] is None
    assert "MDEs: none (the baselines alone)" in (req.out / "report.md").read_text()
    ran.clear()
    runner.evaluate(req)  # resumed as it was made: nothing left to run
    assert ran == []


def test_eval_without_mdes_names_the_methods_that_need_them_and_the_baselines(tmp_path, monkeypatch, capsys):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    base = ["eval", "--task", req.task, "--trials", "2", "--out", str(req.out), "--quiet"]
    code, text = run_cli(monkeypatch, capsys, *base)  # every method by default, ours among them
    one_line_exit_2(code, text, "--mdes", "ours and one-queue", "simulator-only, analytical-only, random-model")
    code, text = run_cli(monkeypatch, capsys, *base, "--methods", "simulator-only", "--methods", "one-queue")
    one_line_exit_2(code, text, "--mdes", "one-queue plan with learned preconditions")
    assert ran == [] and not req.out.exists()
    code, text = run_cli(monkeypatch, capsys, *base, "--methods", "random-model")
    assert code == 0, text
    assert sorted(ran) == [("random-model", 0), ("random-model", 1)]


def test_trials_made_with_mdes_and_without_them_are_not_resumed_by_the_other(tmp_path, monkeypatch):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    alone = _baselines_alone(req)
    runner.evaluate(alone)
    before = (req.out / TRIALS).read_bytes()
    with pytest.raises(UserError, match=r"trials made without MDEs \(the baselines alone\), where this run "
                                         r"gives --mdes; choose another --out") as e:
        runner.evaluate(dataclasses.replace(alone, mdes_dir=req.mdes_dir))  # the same baselines, now with MDEs
    assert "\n" not in str(e.value)
    assert (req.out / TRIALS).read_bytes() == before

    with_mdes = dataclasses.replace(req, out=tmp_path / "EVAL2")
    runner.evaluate(with_mdes)
    with pytest.raises(UserError, match="trials made with MDEs, where this run gives no --mdes"):
        runner.evaluate(dataclasses.replace(alone, out=with_mdes.out))
