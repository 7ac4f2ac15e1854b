"""`pipe reproduce`'s orchestration with every stage recorded instead of run: which requests each
stage is given (tasks, budgets, seeds, workers, the recipe's settings) and where each reads and writes.
The stages themselves run for real in test_reproduce.py."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import pytest
from cli_helpers import run_cli
from test_door import make_all_pairs

from pipeline import reproduce as rp
from pipeline.augment.source import EpisodeTransitions
from pipeline.recipe import parse_recipe
from planner.constants import TASK_SKILLS
from planner.errors import UserError

BOX, DRAWER = "rod-in-box", "rod-in-drawer"


def _recipe(episodes: dict[str, int]):
    return parse_recipe({
        "name": "tiny", "seed": 5, "collect": {"episodes": episodes, "sim_workers": 1},
        "augment": {"n_noise": 2, "deviation": "paper"}, "train": {"max_epochs": 3, "dmax": "paper"},
        "eval": {"trials": 6, "methods": ["ours", "simulator-only"], "planner": {"max_expansions": 77}},
    }, "tiny.toml")


def _pairs_of(*tasks: str, without: tuple[str, str] | None = None) -> dict:
    """A dataset's pairs with rows of every skill of `tasks` (as every model labels each transition, a
    skill's pairs all hold the same tasks), but `without`'s (task, skill)."""
    pairs: dict = {}
    for task in tasks:
        for skill in TASK_SKILLS[task]:
            if (task, skill) != without:
                pairs.setdefault(skill, {"skill": skill, "tasks": []})["tasks"].append(task)
    return pairs


@dataclass(frozen=True)
class _Summary:  # a collection that added episodes (a rerun's adds none: pipeline.collect.runner.CollectSummary)
    task: str
    new: tuple = ("episode",)


class _Stages:
    def __init__(self, monkeypatch):
        self.calls: list[tuple] = []
        monkeypatch.setattr(rp, "collect", lambda req, progress: self.calls.append(("collect", req)) or _Summary(req.task))
        monkeypatch.setattr(rp, "load_runs", self._load_runs)
        monkeypatch.setattr(rp, "build_tables", self._build_tables)
        monkeypatch.setattr(rp, "train_all", self._train_all)
        monkeypatch.setattr(rp, "evaluate", lambda req, progress: self.calls.append(("eval", req)) or {req.task: "r"})

    def _load_runs(self, run_dirs):
        self.calls.append(("load", list(run_dirs)))
        return [EpisodeTransitions(f"{Path(d).name}/episode_{n:06d}", Path(d).name) for d in run_dirs for n in range(2)]

    def _build_tables(self, sources, data, config, pinned=None):
        self.calls.append(("augment", [s.episode for s in sources], data, config, pinned))
        return {"tables": 9, "pairs": _pairs_of(BOX, DRAWER)}

    def _train_all(self, data, mdes, seed, config):
        self.calls.append(("train", data, mdes, seed, config))
        make_all_pairs(mdes)  # what eval's requests load
        return {"pairs": 4}


def test_reproduce_runs_each_stage_on_the_recipes_settings_in_order(tmp_path, monkeypatch):
    stages = _Stages(monkeypatch)
    recipe = _recipe({BOX: 3})
    said: list[str] = []
    clock = iter([1.0, 3.0, 10.0, 13.0, 20.0, 27.0, 30.0, 41.0])  # each stage's start and end
    monkeypatch.setattr(rp, "time", SimpleNamespace(perf_counter=lambda: next(clock)))  # this module's clock only
    res = rp.reproduce(recipe, tmp_path / "out", workers=2, say=said.append)
    lay = res.layout
    assert [c[0] for c in stages.calls] == ["collect", "load", "augment", "train", "eval"]
    (_, col), (_, loaded), (_, episodes, data, aug, pinned), (_, tdata, mdes, seed, tcfg), (_, ev) = stages.calls
    assert (col.run_dir, col.task, col.episodes, col.seed, col.workers, col.recipe_name) == (
        tmp_path / "out" / "runs" / BOX, BOX, 3, 5, 2, "tiny")
    assert col.config == recipe.collect and col.sim_workers == 1
    assert loaded == [lay.run(BOX)] and episodes == [f"{BOX}/episode_000000", f"{BOX}/episode_000001"]
    assert (data, aug.seed, aug.n_noise, aug.deviation, pinned) == (tmp_path / "out" / "data", 5, 2, "paper", None)
    assert (tdata, mdes, seed, tcfg.seed, tcfg.max_epochs, tcfg.dmax) == (lay.data, lay.mdes, 5, 5, 3, "paper")
    assert (ev.task, ev.mdes_dir, ev.trials, ev.out, ev.methods, ev.seed, ev.workers) == (
        BOX, tmp_path / "out" / "mdes", 6, tmp_path / "out" / "eval", ("ours", "simulator-only"), 5, 2)
    assert ev.planner.max_expansions == 77 and ev.sim_workers == 1
    assert res.collected == {BOX: _Summary(BOX)} and res.dataset == {"tables": 9, "pairs": _pairs_of(BOX, DRAWER)}
    assert res.metrics == {"pairs": 4} and res.results == {BOX: "r"}
    assert res.stage_seconds == {"collect": 2.0, "augment": 3.0, "train": 7.0, "eval": 11.0}
    assert said == [f"collect {BOX}: 3 episodes", "augment", "train", f"eval {BOX}: 6 trials x 2 methods"]


def test_only_the_recipes_tasks_are_collected_and_evaluated_in_task_order(tmp_path, monkeypatch):
    stages = _Stages(monkeypatch)
    recipe = _recipe({DRAWER: 2, BOX: 4})
    assert rp.recipe_tasks(recipe) == [BOX, DRAWER]
    assert rp.recipe_tasks(_recipe({DRAWER: 2})) == [DRAWER]
    rp.collect_stage(recipe, rp.ReproduceLayout(tmp_path), workers=1)
    assert [(c[1].task, c[1].episodes, c[1].run_dir) for c in stages.calls] == [
        (BOX, 4, tmp_path / "runs" / BOX), (DRAWER, 2, tmp_path / "runs" / DRAWER)]


def test_the_augment_stage_keeps_what_it_is_told_and_pins_splits(tmp_path, monkeypatch):
    stages = _Stages(monkeypatch)
    recipe = _recipe({BOX: 2})
    pinned = {f"{BOX}/episode_000000": "test"}
    rp.augment_stage(recipe, [tmp_path / BOX], tmp_path / "data", keep=lambda e: e.episode.endswith("1"), pinned=pinned)
    (_, _), (_, episodes, data, config, got) = stages.calls
    assert episodes == [f"{BOX}/episode_000001"] and got == pinned and config == recipe.augment_config()


def test_the_eval_stage_takes_other_methods_when_given(tmp_path, monkeypatch):
    stages = _Stages(monkeypatch)
    make_all_pairs(tmp_path / "mdes")
    rp.eval_stage(_recipe({BOX: 2}), tmp_path / "mdes", tmp_path / "eval", methods=("ours",))
    assert [c[1].methods for c in stages.calls] == [("ours",)]


@pytest.mark.parametrize("without", [(DRAWER, "lift-and-drop"), (DRAWER, "open-drawer"), (BOX, "pick")])
def test_the_augment_stage_stops_the_loop_when_a_task_has_no_rows_of_a_skill_it_plans_with(tmp_path, monkeypatch,
                                                                                          without):
    _Stages(monkeypatch)
    monkeypatch.setattr(rp, "build_tables", lambda *a, **k: {"pairs": _pairs_of(BOX, DRAWER, without=without)})
    task, skill = without
    with pytest.raises(UserError, match=f"the 2 {task} episodes its tables hold executed no {skill} .*cannot plan "
                                        f"{task}; collect more {task} episodes"):
        rp.augment_stage(_recipe({BOX: 2, DRAWER: 2}), [tmp_path / BOX, tmp_path / DRAWER], tmp_path / "data")
    other = {BOX: DRAWER, DRAWER: BOX}[task]  # a recipe of the other task alone does not ask for them
    rp.augment_stage(_recipe({other: 2}), [tmp_path / other], tmp_path / "data")


def test_a_task_without_rows_at_all_is_named_with_every_skill_it_plans_with(tmp_path, monkeypatch):
    _Stages(monkeypatch)
    monkeypatch.setattr(rp, "build_tables", lambda *a, **k: {"pairs": _pairs_of(BOX)})
    with pytest.raises(UserError, match=f"the 2 {DRAWER} episodes its tables hold executed no open-drawer, "
                                        "pick or lift-and-drop "):
        rp.augment_stage(_recipe({BOX: 2, DRAWER: 2}), [tmp_path / BOX, tmp_path / DRAWER], tmp_path / "data")


@pytest.mark.parametrize("name, path", [("runs", "runs"), ("data", "data"), ("mdes", "mdes"), ("eval", "eval")])
def test_the_layout_names_each_stages_directory(tmp_path, name, path):
    lay = rp.ReproduceLayout(tmp_path)
    assert getattr(lay, name) == tmp_path / path
    assert lay.run(DRAWER) == tmp_path / "runs" / DRAWER


class _Recorded(UserError):
    """Raised by a stand-in stage once it has recorded its seed: the command ends there, in one line."""


def _record_seed(seeds: list, seed_of=lambda args, kwargs: args[0].seed):
    """A stand-in stage that records the seed it is given (by default its request's) and stops."""
    def stage(*args, **kwargs):
        seeds.append(seed_of(args, kwargs))
        raise _Recorded("recorded")
    return stage


@pytest.mark.parametrize("stage", ["collect", "augment", "train", "eval"])
def test_a_stage_run_by_hand_on_a_recipe_takes_its_seed_as_reproduce_does(stage, tmp_path, monkeypatch, capsys):
    from pipeline.augment import runs, tables
    from pipeline.collect import runner as collect_runner
    from pipeline.evaluate import runner as eval_runner
    from pipeline.runs import kinds
    from pipeline.train import trainer

    seeds: list[int] = []
    monkeypatch.setattr(collect_runner, "collect", _record_seed(seeds))
    monkeypatch.setattr(eval_runner, "evaluate", _record_seed(seeds))
    monkeypatch.setattr(kinds, "require_run_dir", lambda run: None)
    monkeypatch.setattr(runs, "load_runs", lambda dirs, progress: [])
    monkeypatch.setattr(tables, "build_tables", _record_seed(seeds, lambda args, kwargs: args[2].seed))
    monkeypatch.setattr(tables, "read_dataset", lambda data: {})
    monkeypatch.setattr(trainer, "resolve_pairs", lambda pairs, dataset, data: [])
    monkeypatch.setattr(trainer, "training_units", lambda dataset, names, per_task: [])
    monkeypatch.setattr(trainer, "train_all", _record_seed(seeds, lambda args, kwargs: kwargs["seed"]))
    make_all_pairs(tmp_path / "mdes")
    recipe = tmp_path / "tiny.toml"
    recipe.write_text("seed = 5\n")
    args = {"collect": ["collect", "--task", BOX, "--episodes", "1"], "augment": ["augment", str(tmp_path / "run")],
            "train": ["train", str(tmp_path / "data")],
            "eval": ["eval", "--task", BOX, "--mdes", str(tmp_path / "mdes"), "--trials", "1"]}[stage]
    for n, extra in enumerate([["--recipe", str(recipe)], ["--recipe", str(recipe), "--seed", "7"], []]):
        code, text = run_cli(monkeypatch, capsys, *args, "--out", str(tmp_path / f"out{n}"), "--quiet", *extra)
        assert (code, text.strip().splitlines()[-1]) == (2, "error: recorded"), text
    assert seeds == [5, 7, 0]  # the recipe's (what `pipe reproduce` gives the stage), --seed's, the default


@pytest.mark.parametrize("stage", ["collect", "eval"])
def test_a_stage_run_by_hand_on_a_recipe_takes_its_budget_as_reproduce_does(stage, tmp_path, monkeypatch, capsys):
    from pipeline.collect import runner as collect_runner
    from pipeline.evaluate import runner as eval_runner

    budgets: list[int] = []
    monkeypatch.setattr(collect_runner, "collect", _record_seed(budgets, lambda args, kwargs: args[0].episodes))
    monkeypatch.setattr(eval_runner, "evaluate", _record_seed(budgets, lambda args, kwargs: args[0].trials))
    recipe = tmp_path / "tiny.toml"
    recipe.write_text("[collect.episodes]\nrod-in-box = 3\n[eval]\ntrials = 4\n")
    args, option, key = {"collect": (["collect", "--task", BOX], "--episodes", "collect.episodes for rod-in-box"),
                         "eval": (["eval", "--task", BOX, "--methods", "analytical-only"], "--trials",
                                  "eval.trials")}[stage]
    for n, extra in enumerate([["--recipe", str(recipe)], ["--recipe", str(recipe), option, "2"]]):
        code, text = run_cli(monkeypatch, capsys, *args, "--out", str(tmp_path / f"out{n}"), "--quiet", *extra)
        assert (code, text.strip().splitlines()[-1]) == (2, "error: recorded"), text
    assert budgets == [{"collect": 3, "eval": 4}[stage], 2]  # the recipe's (what `pipe reproduce` gives), the option's
    code, text = run_cli(monkeypatch, capsys, *args, "--out", str(tmp_path / "out9"), "--quiet")
    assert (code, text.strip()) == (2, f"error: {option}: give it, or a --recipe whose {key} sets it"), text
    if stage == "collect":  # a recipe that collects for the other task only
        recipe.write_text("name = 'drawer-only'\n[collect.episodes]\nrod-in-drawer = 3\n")
        code, text = run_cli(monkeypatch, capsys, *args, "--out", str(tmp_path / "out9"), "--quiet", "--recipe",
                             str(recipe))
        assert text.strip().endswith("whose collect.episodes for rod-in-box sets it (recipe drawer-only does not)")
    assert budgets == [{"collect": 3, "eval": 4}[stage], 2] and not (tmp_path / "out9").exists()


def test_an_output_holds_one_recipe_and_a_rerun_with_other_settings_is_refused_before_any_stage(tmp_path, monkeypatch):
    stages = _Stages(monkeypatch)
    recipe = _recipe({BOX: 2})
    rp.reproduce(recipe, tmp_path)
    record = (tmp_path / "recipe.json").read_text()
    assert '"trials": 6' in record and "sim_workers" not in record and '"name"' not in record
    n = len(stages.calls)
    # what does not change the files: the name, the simulator workers, the one-shot comparison
    same = parse_recipe({"name": "renamed", "seed": 5, "collect": {"episodes": {BOX: 2}, "sim_workers": 2},
                         "augment": {"n_noise": 2, "deviation": "paper"}, "train": {"max_epochs": 3, "dmax": "paper"},
                         "eval": {"trials": 6, "methods": ["ours", "simulator-only"], "sim_workers": 2,
                                  "planner": {"max_expansions": 77}}, "rounds": {"one_shot": True}}, "renamed.toml")
    rp.claim_output(tmp_path, same)
    assert (tmp_path / "recipe.json").read_text() == record
    for changed, words in (
            ({"eval": {"trials": 3}}, "eval.trials = 6, not 3"),
            ({"collect": {"episodes": {BOX: 2, DRAWER: 1}}}, "no collect.episodes.rod-in-drawer, not 1"),
            ({"eval": {"methods": ["ours"]}}, "eval.methods = ['ours', 'simulator-only'], not ['ours']"),
            ({"seed": 6}, "seed = 5, not 6")):
        other = parse_recipe(rp_merged(changed), "tiny.toml")
        with pytest.raises(UserError) as e:
            rp.reproduce(other, tmp_path)
        assert str(e.value) == (f"{tmp_path} was made with {words}; rerun with the same recipe and options to resume, "
                                "or choose another --out")
    with pytest.raises(UserError, match=r"was made with rounds.rounds = 1, not 2; "):
        rp.claim_output(tmp_path, recipe, rounds=2)
    assert len(stages.calls) == n and (tmp_path / "recipe.json").read_text() == record  # no stage ran again
    (tmp_path / "recipe.json").write_text('{"schema_version": 1, "recipe": [')
    with pytest.raises(UserError, match=r"recipe.json is not valid JSON .*; delete .*recipe.json if the output should "
                                        r"take the new settings$"):
        rp.reproduce(recipe, tmp_path)


def rp_merged(changed: dict) -> dict:
    from pipeline.recipe import merged

    base = {"name": "tiny", "seed": 5, "collect": {"episodes": {BOX: 2}, "sim_workers": 1},
            "augment": {"n_noise": 2, "deviation": "paper"}, "train": {"max_epochs": 3, "dmax": "paper"},
            "eval": {"trials": 6, "methods": ["ours", "simulator-only"], "planner": {"max_expansions": 77}}}
    return merged(base, changed)


@pytest.mark.parametrize("command, args, module, name", [
    ("reproduce", [], "pipeline.reproduce.reproduce", "tiny"),
    ("reproduce", ["--rounds", "2"], "pipeline.rounds.reproduce_rounds", "tiny"),
    ("learning-curve", ["--fractions", "1"], "pipeline.curve.learning_curve", "curve-tiny")])
def test_a_whole_loop_takes_seed_and_trials_in_place_of_its_recipes_and_names_its_default_directory_after_the_seed(
        command, args, module, name, tmp_path, monkeypatch, capsys):
    seen: list[tuple] = []  # (the recipe a stage was given, its output directory)
    if command == "learning-curve":  # learning_curve(CurveRequest), the others (recipe, out, ...)
        record = lambda args, kwargs: (args[0].recipe, args[0].out)  # noqa: E731
    else:
        record = lambda args, kwargs: (args[0], args[1])  # noqa: E731
    monkeypatch.setattr(module, _record_seed(seen, record))
    monkeypatch.chdir(tmp_path)
    Path("tiny.toml").write_text("seed = 5\n[collect.episodes]\nrod-in-box = 2\n[eval]\ntrials = 6\n")
    for extra in ([], ["--seed", "9"], ["--seed", "0", "--trials", "3"], ["--trials", "4"]):
        code, text = run_cli(monkeypatch, capsys, command, "--recipe", "tiny.toml", "--quiet", *args, *extra)
        assert (code, text.strip().splitlines()[-1]) == (2, "error: recorded"), text
    assert [(rec.seed, rec.eval.trials, rec.collect.episodes, str(out)) for rec, out in seen] == [
        (5, 6, {BOX: 2}, f"out/{name}"), (9, 6, {BOX: 2}, f"out/{name}-seed9"),
        (0, 3, {BOX: 2}, f"out/{name}-seed0"), (5, 4, {BOX: 2}, f"out/{name}")]
    for bad in (["--seed", "-1"], ["--trials", "0"]):
        code, text = run_cli(monkeypatch, capsys, command, "--recipe", "tiny.toml", *bad, *args)
        assert code == 2 and bad[0] in text and len(seen) == 4
