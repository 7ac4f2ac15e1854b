"""Collection in rounds: the small recipe in 2 rounds end to end (killed in round 1 and resumed),
and the split and budget rules it rests on."""

import dataclasses
import json
from pathlib import Path

import pytest
from run_helpers import fingerprints, manifest_content

from pipeline import rounds as rounds_mod
from pipeline.augment.splits import SPLITS, extend_split, split_episodes
from pipeline.evaluate.compare import binomial_two_sided
from pipeline.recipe import load_recipe
from pipeline.rounds import ROUND_FILE, reproduce_rounds, round_sizes
from pipeline.runs.manifest import read_manifest
from planner.errors import UserError

TASK = "rod-in-box"


def test_round_sizes_split_the_budget_evenly_earlier_rounds_larger():
    assert round_sizes(26, 3) == [9, 9, 8] and round_sizes(17, 3) == [6, 6, 5] and round_sizes(8, 2) == [4, 4]
    assert sum(round_sizes(43, 7)) == 43
    with pytest.raises(UserError, match="rounds"):
        round_sizes(2, 3)


def test_the_exploration_rule_is_checked_and_recorded_only_when_not_the_default():
    from pipeline.collect.runner import CollectRequest
    from pipeline.recipe import RecipeError, parse_recipe

    assert parse_recipe({"rounds": {"explore": "boundary"}}, "r.toml").rounds.explore == "boundary"
    with pytest.raises(RecipeError, match="field 'rounds.explore': unknown exploration rule; expected one of widen, boundary, disagreement \\(got 'seek'\\)"):
        parse_recipe({"rounds": {"explore": "seek"}}, "r.toml")
    rec = parse_recipe({}, "r.toml")
    base = dict(run_dir=Path("/nonexistent/run"), task="rod-in-box", episodes=2, seed=1, config=rec.collect,
                recipe_name="r", round=1, explore_band=0.5)
    assert "explore" not in CollectRequest(**base).identity()  # runs made before the choice still resume
    assert CollectRequest(**base, explore="boundary").identity()["explore"] == "boundary"
    with pytest.raises(UserError, match="exploration rule"):
        CollectRequest(**base, explore="seek")


def test_exploration_by_disagreement_needs_a_committee_and_gives_it_to_the_exploring_episodes(tmp_path):
    from pipeline.collect.runner import CollectRequest
    from pipeline.recipe import RecipeError, parse_recipe

    rec = parse_recipe({"rounds": {"explore": "disagreement", "committee": 3}}, "r.toml")
    assert (rec.rounds.explore, rec.rounds.committee) == ("disagreement", 3)
    for bad in ({"explore": "disagreement"}, {"committee": 2}, {"explore": "boundary", "committee": 2}):
        with pytest.raises(RecipeError, match='field \'rounds\': explore = "disagreement" needs committee >= 2'):
            parse_recipe({"rounds": bad}, "r.toml")
    for bad in (0, 33, 10**30):  # a committee of 10**30 would train MDE sets without end
        with pytest.raises(RecipeError, match=rf"field 'rounds.committee': Input should be (greater|less) than or equal to (1|32) \(got {bad}\)"):
            parse_recipe({"rounds": {"explore": "disagreement", "committee": bad}}, "r.toml")
    assert parse_recipe({"rounds": {"explore": "disagreement", "committee": 32}}, "r.toml").rounds.committee == 32
    mdes, members = tmp_path / "mdes", [tmp_path / "seed_1", tmp_path / "seed_2"]
    for d in (mdes, *members):
        d.mkdir()
    base = dict(run_dir=tmp_path / "run", task="rod-in-box", episodes=4, seed=1, config=rec.collect,
                recipe_name="r", round=1, explore_band=0.5, explore="disagreement", mdes_dir=mdes, rotation=("ours",))
    req = CollectRequest(**base, committee=tuple(members))
    assert req.identity()["explore"] == "disagreement"
    assert req.identity()["committee"] == [str(d.resolve()) for d in members]
    specs = [req.spec(i) for i in req.indices]
    # every other episode explores, with the committee and no band; its manifest entry says so
    assert [(s.explore_band, len(s.committee)) for s in specs] == [(0.0, 0), (0.0, 2)] * 2
    assert specs[1].extra == {"round": 1, "mdes": str(mdes.resolve()), "explore_band": 0.0,
                              "explore": "disagreement", "committee": [str(d.resolve()) for d in members]}
    assert "committee" not in specs[0].extra and "explore" not in specs[0].extra
    with pytest.raises(UserError, match="needs a committee of MDE dirs beside --mdes"):
        CollectRequest(**base)
    with pytest.raises(UserError, match="only it uses one"):
        CollectRequest(**{**base, "explore": "widen"}, committee=tuple(members))
    with pytest.raises(UserError, match="committee MDE directory .*seed_9 does not exist"):
        CollectRequest(**base, committee=(tmp_path / "seed_9",))


def test_later_rounds_may_keep_baselines_beside_ours_and_ours_explores_every_other_turn():
    from pipeline.collect.runner import CollectRequest
    from pipeline.recipe import RecipeError, parse_recipe

    assert parse_recipe({}, "r.toml").rounds.methods == ("ours",)
    rec = parse_recipe({"rounds": {"methods": ["ours", "random-model"]}}, "r.toml")
    assert rec.rounds.methods == ("ours", "random-model")
    with pytest.raises(RecipeError, match="field 'rounds.methods': must include 'ours'"):
        parse_recipe({"rounds": {"methods": ["random-model"]}}, "r.toml")
    with pytest.raises(RecipeError, match="field 'rounds.methods': unknown method 'oracle'"):
        parse_recipe({"rounds": {"methods": ["ours", "oracle"]}}, "r.toml")
    by_task = parse_recipe({"rounds": {"methods": {"rod-in-drawer": ["ours", "random-model"]}}}, "r.toml").rounds
    assert by_task.methods_for("rod-in-drawer") == ("ours", "random-model") and by_task.methods_for("rod-in-box") == ("ours",)
    with pytest.raises(RecipeError, match="field 'rounds.methods': rod-in-box: must include 'ours'"):
        parse_recipe({"rounds": {"methods": {"rod-in-box": ["simulator-only"]}}}, "r.toml")
    with pytest.raises(RecipeError, match="field 'rounds.methods': an empty table"):
        parse_recipe({"rounds": {"methods": {}}}, "r.toml")
    with pytest.raises(RecipeError, match=r"field 'rounds.methods': unknown tasks \['rod-in-cup'\]"):
        parse_recipe({"rounds": {"methods": {"rod-in-cup": ["ours"]}}}, "r.toml")

    def plan(rotation, first):
        req = CollectRequest(run_dir=Path("/nonexistent/run"), task="rod-in-box", episodes=8, seed=1,
                             config=rec.collect, recipe_name="r", round=1, explore_band=0.5,
                             first_index=first, rotation=rotation, mdes_dir=Path(__file__).parent)  # never read
        return [(s.method, s.explore_band) for s in map(req.spec, req.indices)]

    # ours alone: the odd-numbered episodes explore, as before there was a choice
    assert plan(("ours",), 9) == [("ours", 0.5 if i % 2 else 0.0) for i in range(9, 17)]
    # with a baseline: the modes alternate by episode number, and every other episode of ours explores
    mixed = plan(("ours", "random-model"), 9)
    assert [m for m, _ in mixed] == ["random-model", "ours"] * 4
    assert [b for m, b in mixed if m == "ours"] == [0.5, 0.0, 0.5, 0.0]  # episodes 10, 12, 14, 16
    assert all(b == 0.0 for m, b in mixed if m != "ours")
    two = plan(("ours", "ours", "random-model"), 0)  # ours' turns 0, 1 | 2, 3 | 4, 5 | ...
    assert [b for m, b in two if m == "ours"] == [0.0, 0.5, 0.0, 0.5, 0.0, 0.5]


def test_the_paper_rounds_recipe_is_the_paper_budget_in_three_rounds_with_a_baseline_kept_in_the_drawer():
    from pipeline.recipe import DATASETS_DIR

    paper, rounds = load_recipe("paper"), load_recipe("paper-rounds")
    assert rounds.collect == paper.collect and rounds.augment == paper.augment and rounds.seed == paper.seed
    assert rounds.rounds.rounds == 3 and rounds.rounds.one_shot and rounds.rounds.explore_band == 1.0
    assert rounds.train.dmax == "capped" and rounds.train.per_task
    kept = {t: rounds.rounds.methods_for(t) for t in paper.collect.episodes}
    assert kept == {"rod-in-box": ("ours",), "rod-in-drawer": ("ours", "random-model")}
    committee = load_recipe("paper-rounds-committee")  # the same, exploring where three MDE sets disagree
    assert dataclasses.replace(committee, name=rounds.name, source=rounds.source, rounds=rounds.rounds) == rounds
    assert dataclasses.replace(committee.rounds, explore="widen", committee=1, explore_band=1.0) == rounds.rounds
    assert (committee.rounds.explore, committee.rounds.committee) == ("disagreement", 3)
    kept_too = load_recipe("paper-rounds-committee-kept")  # the committee, analytical-only kept in RodInBox's rounds
    assert dataclasses.replace(kept_too, name=committee.name, source=committee.source, rounds=committee.rounds) == committee
    assert kept_too.rounds.methods_for("rod-in-box") == ("ours", "analytical-only")
    assert kept_too.rounds.methods_for("rod-in-drawer") == committee.rounds.methods_for("rod-in-drawer")
    assert dataclasses.replace(kept_too.rounds, methods=committee.rounds.methods) == committee.rounds
    # every built-in recipe reads, and each names itself after its file
    for path in DATASETS_DIR.glob("*.toml"):
        assert load_recipe(path.stem).name == path.stem


def test_extend_split_keeps_pinned_episodes_and_splits_the_new_ones():
    first = {f"box/episode_{i:06d}": "rod-in-box" for i in range(9)}
    pinned = split_episodes(first, seed=5).of()
    more = {**first, **{f"box/episode_{i:06d}": "rod-in-box" for i in range(9, 18)}}
    split = extend_split(pinned, more, seed=5)
    of = split.of()
    assert all(of[e] == s for e, s in pinned.items())  # no episode changes split
    new = {e: s for e, s in of.items() if e not in pinned}
    assert len(new) == 9 and {"train", "val", "test"} <= set(new.values())
    assert sorted(of) == sorted(more)
    # too few new episodes to split: they train
    few = extend_split(pinned, {**first, "box/episode_000100": "rod-in-box"}, seed=5).of()
    assert few["box/episode_000100"] == "train"
    with pytest.raises(ValueError, match="pinned"):
        extend_split({"a": "holdout"}, {"a": "rod-in-box"}, seed=0)
    assert SPLITS == ("train", "val", "test")


class _Killed(Exception):
    pass


@pytest.fixture(scope="module")
def two_rounds(tmp_path_factory, job_workers):
    """The small recipe in 2 rounds; the first attempt dies in round 1's training, the rerun resumes
    and also collects the same budget in one shot for the comparison."""
    out = tmp_path_factory.mktemp("rounds")
    recipe = load_recipe("small")
    real_train = rounds_mod.train_stage
    calls = []

    def dying_train(rec, data, mdes):
        calls.append(data)
        if "ROUND_1" in str(data) and len(calls) == 2:
            raise _Killed("killed in round 1")
        return real_train(rec, data, mdes)

    mp = pytest.MonkeyPatch()
    mp.setattr(rounds_mod, "train_stage", dying_train)
    with pytest.raises(_Killed):
        reproduce_rounds(recipe, out, 2, workers=job_workers)
    round0 = {p: p.stat().st_mtime_ns for p in (out / "ROUND_0").rglob("*") if p.is_file()}
    summary = reproduce_rounds(recipe, out, 2, one_shot=True, workers=job_workers)
    mp.undo()
    return recipe, out, summary, round0, calls


def test_a_killed_run_resumes_in_its_round_and_leaves_earlier_rounds_untouched(two_rounds):
    _, out, _, round0, calls = two_rounds
    assert round0 and (out / "ROUND_0" / ROUND_FILE) in round0
    after = {p: p.stat().st_mtime_ns for p in (out / "ROUND_0").rglob("*") if p.is_file()}
    assert after == round0  # not one file of round 0 rewritten
    assert [("ROUND_0" in str(c), "ROUND_1" in str(c)) for c in calls] == [(True, False), (False, True), (False, True),
                                                                         (False, False)]  # then one-shot's


def test_a_finished_run_reruns_without_collecting_training_or_rewriting_one_shot(two_rounds, job_workers):
    recipe, out, summary, _, _ = two_rounds
    before = {p: p.stat().st_mtime_ns for p in (out / "ONE_SHOT").rglob("*") if p.is_file()}
    assert out / "ONE_SHOT" / "size_1" / ROUND_FILE in before
    said: list[str] = []
    again = reproduce_rounds(recipe, out, 2, one_shot=True, workers=job_workers, say=said.append)
    assert said == ["round 0: done earlier", "round 1: done earlier", "one-shot: done earlier"]
    assert {p: p.stat().st_mtime_ns for p in (out / "ONE_SHOT").rglob("*") if p.is_file()} == before
    assert json.loads(json.dumps(again)) == json.loads(json.dumps(summary))


def test_rounds_collect_the_budget_with_ours_and_record_who_planned(two_rounds):
    recipe, out, summary, _, _ = two_rounds
    for task, total in recipe.collect.episodes.items():
        e0, _ = read_manifest(out / "ROUND_0" / "runs" / task)
        e1, _ = read_manifest(out / "ROUND_1" / "runs" / task)
        sizes = round_sizes(total, 2)
        assert sorted(e["episode"] for e in e0) == list(range(sizes[0]))
        assert sorted(e["episode"] for e in e1) == list(range(sizes[0], total))  # numbered after round 0's
        assert all(e["round"] == 0 and e["mdes"] is None and e["planner"] != "ours" for e in e0)
        assert all(e["round"] == 1 and e["planner"] == "ours" for e in e1)
        assert all(e["mdes"] == str((out / "ROUND_0" / "mdes").resolve()) for e in e1)
        bands = {e["episode"] % 2: e["explore_band"] for e in e1}
        assert bands == {0: 0.0, 1: recipe.rounds.explore_band}  # every other episode explores
    assert (out / "rounds.json").is_file() and (out / "rounds.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "| rounds | 1 |" in report
    rows = summary["points"]
    assert {(r["collection"], r["round"], r["task"]) for r in rows} == {
        (c, k, t) for c in ("rounds", "one-shot") for k in (0, 1) for t in recipe.collect.episodes}
    assert all(r["method"] == "ours" and r["trials"] == recipe.eval.trials for r in rows)


def test_one_shot_collects_the_same_budget_and_is_compared_trial_by_trial(two_rounds):
    recipe, out, summary, _, _ = two_rounds
    for task, total in recipe.collect.episodes.items():
        e, _ = read_manifest(out / "ONE_SHOT" / "runs" / task)
        first = round_sizes(total, 2)[0]  # round 0's episodes are shared; one-shot collects the rest
        assert sorted(x["episode"] for x in e) == list(range(first, total))
        assert all(x["planner"] in recipe.collect.methods_for(task) for x in e)
    points = {(r["collection"], r["round"], r["task"]): r for r in summary["points"]}
    paired = summary["paired"]
    assert {(r["round"], r["task"], r["method"]) for r in paired} == {(1, t, "ours") for t in recipe.collect.episodes}
    for r in paired:  # A is one-shot, B rounds: the same counts as each collection's own evaluation
        assert r["trials"] == recipe.eval.trials
        assert r["successes"] == [points[(c, 1, r["task"])]["successes"] for c in ("one-shot", "rounds")]
        assert r["success_p"] == binomial_two_sided(r["only_a_succeeded"], r["only_a_succeeded"] + r["only_b_succeeded"])
    report = (out / "report.md").read_text()
    assert "trial by trial" in report and sum(line.startswith("| 1 | rod-in-") for line in report.splitlines()) == 2


def test_a_round_planned_with_mdes_gives_the_same_episodes_on_1_and_2_workers(two_rounds, tmp_path):
    recipe, out, _, _, _ = two_rounds
    # the expansion limit, not the clock, ends every search, so the episodes can be compared bit for
    # bit; RodInBox alone keeps the test short (each task's episodes are collected independently)
    planner = dataclasses.replace(recipe.collect.planner, timeout_s=3600.0)
    box = {TASK: recipe.collect.episodes[TASK]}
    recipe = dataclasses.replace(recipe, collect=dataclasses.replace(recipe.collect, planner=planner, episodes=box))
    runs = {}
    for workers in (1, 2):
        plan = rounds_mod.RoundsPlan(recipe, tmp_path / f"workers_{workers}", 2)
        rounds_mod._collect_round(plan, 1, out / "ROUND_0" / "mdes", workers, rounds_mod.SILENT, lambda msg: None)
        runs[workers] = {t: plan.layout(1).run(t) for t in plan.tasks}
    for t, run in runs[1].items():
        entries = manifest_content(run)
        assert [e["episode"] for e in entries] == list(range(rounds_mod.round_sizes(box[TASK], 2)[0], box[TASK]))
        # ours planned with round 0's MDEs, exploring every other episode, and executed skills
        assert {e["planner"] for e in entries} == {"ours"} and {e["explore_band"] for e in entries} == {
            0.0, recipe.rounds.explore_band}
        assert sum(e["n_transitions"] for e in entries) > 0
        assert fingerprints(runs[2][t]) == fingerprints(run) != {}
        assert manifest_content(runs[2][t]) == entries


def test_a_committee_is_trained_once_beside_the_rounds_mdes_and_plans_the_exploring_episodes(two_rounds, tmp_path):
    import shutil

    from pipeline.train.trainer import METRICS_FILE

    recipe, out, _, _, _ = two_rounds
    # the expansion limit, not the clock, ends every search, so 1 and 2 workers can be compared bit for bit
    planner = dataclasses.replace(recipe.collect.planner, timeout_s=3600.0)
    recipe = dataclasses.replace(
        recipe, collect=dataclasses.replace(recipe.collect, episodes={TASK: 4}, planner=planner),
        rounds=dataclasses.replace(recipe.rounds, explore="disagreement", committee=2))
    plan = rounds_mod.RoundsPlan(recipe, tmp_path, 2)
    shutil.copytree(out / "ROUND_0" / "data", plan.layout(0).data)
    said = []
    rounds_mod._train_committee(plan, 0, said.append)
    [member] = plan.committee(0)
    assert member == tmp_path / "ROUND_0" / "committee" / f"seed_{recipe.seed + 1}" and said
    assert json.loads((member / METRICS_FILE).read_text())["seed"] == recipe.seed + 1
    pair = "lift-and-drop__analytical-pick-place"
    assert (member / pair / "weights.safetensors").read_bytes() != (
        out / "ROUND_0" / "mdes" / pair / "weights.safetensors").read_bytes()  # another seed, another MDE
    files = {p: p.stat().st_mtime_ns for p in member.rglob("*") if p.is_file()}
    rounds_mod._train_committee(plan, 0, said.append)  # a finished member is kept, not trained again
    assert {p: p.stat().st_mtime_ns for p in member.rglob("*") if p.is_file()} == files and len(said) == 1
    rounds_mod._collect_round(plan, 1, out / "ROUND_0" / "mdes", 1, rounds_mod.SILENT, lambda msg: None)
    entries, _ = read_manifest(plan.layout(1).run(TASK))
    assert [(e["episode"], e.get("explore"), e.get("committee")) for e in entries] == [
        (2, None, None), (3, "disagreement", [str(member.resolve())])]
    assert all(e["mdes"] == str((out / "ROUND_0" / "mdes").resolve()) for e in entries)
    run = plan.layout(1).run(TASK)
    first = (fingerprints(run), manifest_content(run))
    shutil.rmtree(plan.layout(1).root)
    rounds_mod._collect_round(plan, 1, out / "ROUND_0" / "mdes", 2, rounds_mod.SILENT, lambda msg: None)
    assert (fingerprints(run), manifest_content(run)) == first and first[0]  # the same episodes on 2 workers
    summary = {"recipe": "r", "rounds": 2, "explore_band": 0.5, "explore": "disagreement", "committee": 2,
               "methods": {TASK: ["ours"]}, "per_task_mdes": False, "points": []}
    assert "exploration by the disagreement of a committee of 2 MDE sets" in rounds_mod.rounds_report(summary)


def test_round_1_trains_on_both_rounds_with_round_0_splits_kept(two_rounds):
    _, out, _, _, _ = two_rounds
    d0 = json.loads((out / "ROUND_0" / "data" / "dataset.json").read_text())
    d1 = json.loads((out / "ROUND_1" / "data" / "dataset.json").read_text())
    of0 = {e: s for s, eps in d0["splits"].items() for e in eps}
    of1 = {e: s for s, eps in d1["splits"].items() for e in eps}
    assert of0 and all(of1[e] == s for e, s in of0.items())
    assert len(of1) > len(of0)


def test_a_damaged_round_file_is_one_line_naming_the_fix(two_rounds, tmp_path):
    _, out, _, _, _ = two_rounds
    good = json.loads((out / "ROUND_0" / ROUND_FILE).read_text())
    bad = tmp_path / ROUND_FILE
    row = good["rows"][0]
    episode = good["splits"]["train"][0]
    for damage in ("{\"round\": 0", json.dumps({**good, "round": -1}),
                   json.dumps({**good, "splits": {"holdout": []}}), json.dumps({**good, "rows": [{"task": "x"}]}),
                   json.dumps({**good, "splits": {**good["splits"], "test": [episode]}}),  # one episode, two splits
                   json.dumps({**good, "rows": [{**row, "round": 1}]}),  # another round's row
                   json.dumps({**good, "rows": [{k: v for k, v in row.items() if k != "collection"}]}),
                   json.dumps({**good, "rows": [{**row, "planning_time_s_median": None}]}),
                   json.dumps({**good, "rows": [row, {**row, "collection": "one-shot"}]})):  # both collections
        bad.write_text(damage)
        with pytest.raises(UserError, match="delete .*round.json to run that round again"):
            rounds_mod.read_round(bad, 0, good["episodes"])
    bad.write_text(json.dumps(good))
    assert rounds_mod.read_round(bad, 0, good["episodes"]) == good
    # a whole file of another run's round: another round, or another budget
    for k, episodes in ((1, good["episodes"]), (0, {t: n + 1 for t, n in good["episodes"].items()})):
        with pytest.raises(UserError, match="another recipe's rounds; choose another --out, or delete"):
            rounds_mod.read_round(bad, k, episodes)
    with pytest.raises(UserError, match="episodes, not round 0 on .* episodes of one-shot collection: another"):
        rounds_mod.read_round(bad, 0, good["episodes"], collection="one-shot")  # a rounds file where one-shot's is


def test_a_rounds_row_carries_the_trusted_and_wrong_interval_and_rows_without_it_still_read(two_rounds, tmp_path):
    _, out, _, _, _ = two_rounds
    good = json.loads((out / "ROUND_0" / ROUND_FILE).read_text())
    judged = [r for r in good["rows"] if r["trusted_and_wrong_rate"] is not None]
    assert judged and all(lo <= r["trusted_and_wrong_rate"] <= hi for r in judged
                          for lo, hi in [r["trusted_and_wrong_ci95"]])
    path = tmp_path / ROUND_FILE
    earlier = {**good, "rows": [{k: v for k, v in r.items() if k != "trusted_and_wrong_ci95"} for r in good["rows"]]}
    path.write_text(json.dumps(earlier))
    assert rounds_mod.read_round(path, 0, good["episodes"]) == earlier  # finished before the interval was recorded
    path.write_text(json.dumps({**good, "rows": [{**good["rows"][0], "trusted_and_wrong_ci95": [0.1]}]}))
    with pytest.raises(UserError, match="delete .*round.json"):
        rounds_mod.read_round(path, 0, good["episodes"])


def test_each_rounds_labels_are_its_episodes_transitions_for_every_model_and_the_report_shows_them(two_rounds):
    from pipeline.augment.tables import load_table

    recipe, out, summary, _, _ = two_rounds
    labels = summary["labels"]
    runs = {("rounds", 0): out / "ROUND_0" / "runs", ("rounds", 1): out / "ROUND_1" / "runs",
            ("one-shot", 0): out / "ROUND_0" / "runs", ("one-shot", 1): out / "ONE_SHOT" / "runs"}
    assert {(r["collection"], r["round"]) for r in labels} == set(runs)
    for r in labels:  # every transition of the round's episodes labels each of the task's models once
        entries, _ = read_manifest(runs[(r["collection"], r["round"])] / r["task"])
        assert r["labels"] == sum(e["skills"].count(r["skill"]) for e in entries) and 0 <= r["wrong"] <= r["labels"]
    data = {"rounds": out / "ROUND_1" / "data", "one-shot": out / "ONE_SHOT" / "size_1" / "data"}
    for (coll, task, skill, model) in {(r["collection"], r["task"], r["skill"], r["model"]) for r in labels}:
        table = load_table(data[coll], f"{skill}__{model}")
        observed = table[(table["augmentation"] == "none") & (table["task"] == task)]
        assert sum(r["wrong"] for r in labels if (r["collection"], r["task"], r["skill"], r["model"])
                   == (coll, task, skill, model)) == int(observed["wrong"].sum())
    report = (out / "report.md").read_text()
    assert "## Labels the episodes of each round gave" in report
    r = labels[0]
    assert f"| {r['task']} | {r['skill']} | {r['model']} | {r['collection']} | {r['wrong']}/{r['labels']} |" in report
