"""The plan, labels and report of collection in rounds, and the learning curve's points and plot,
worked by hand (the rounds end to end, collected, trained and evaluated, are tests/test_rounds.py)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from test_augment import make_episode

from pipeline import curve, rounds
from pipeline.augment.config import AugmentConfig
from pipeline.augment.source import EpisodeTransitions
from pipeline.augment.tables import build_tables, load_table
from pipeline.recipe import parse_recipe
from pipeline.round_labels import labels_table, round_labels
from planner.errors import UserError
from planner.state import ROD0

BOX, DRAWER = "rod-in-box", "rod-in-drawer"
PICK_MODEL = "analytical-pick-place"  # the second model make_episode predicts with


def _recipe(episodes: dict[str, int], **rounds_section):
    raw = {"seed": 7, "collect": {"episodes": episodes}}
    if rounds_section:
        raw["rounds"] = rounds_section
    return parse_recipe(raw, "r.toml")


# --- the plan of the rounds ---------------------------------------------------------------------

def test_round_sizes_at_their_bounds():
    assert rounds.round_sizes(7, 3) == [3, 2, 2] and rounds.round_sizes(5, 5) == [1] * 5
    assert rounds.round_sizes(6, 1) == [6]
    for total, k in ((4, 5), (3, 0), (0, 1)):
        with pytest.raises(UserError, match=f"cannot split {total} episodes into {k} rounds"):
            rounds.round_sizes(total, k)


def test_a_rounds_plan_numbers_each_rounds_episodes_after_the_last_rounds(tmp_path):
    plan = rounds.RoundsPlan(_recipe({BOX: 7, DRAWER: 5}, explore="disagreement", committee=3), tmp_path, 3)
    assert plan.tasks == [BOX, DRAWER]
    assert (plan.sizes(BOX), plan.sizes(DRAWER)) == ([3, 2, 2], [2, 2, 1])
    assert [plan.first(BOX, k) for k in range(4)] == [0, 3, 5, 7]
    assert [plan.first(DRAWER, k) for k in range(4)] == [0, 2, 4, 5]
    assert [plan.budget(k) for k in range(3)] == [{BOX: 3, DRAWER: 2}, {BOX: 5, DRAWER: 4}, {BOX: 7, DRAWER: 5}]
    assert plan.layout(2).root == tmp_path / "ROUND_2" and plan.layout(0).run(BOX) == tmp_path / "ROUND_0/runs" / BOX
    assert plan.one_shot_root == tmp_path / "ONE_SHOT"
    assert plan.one_shot_layout(1).mdes == tmp_path / "ONE_SHOT/size_1/mdes"
    # the committee: the round's MDEs (training seed 7) and two more, seeds 8 and 9
    assert plan.committee_seeds == [8, 9]
    assert plan.committee(1) == [tmp_path / "ROUND_1/committee/seed_8", tmp_path / "ROUND_1/committee/seed_9"]
    alone = rounds.RoundsPlan(_recipe({BOX: 7}), tmp_path, 2)
    assert alone.tasks == [BOX] and alone.committee_seeds == [] and alone.committee(0) == []
    with pytest.raises(UserError, match="cannot split 5 episodes into 6 rounds; give at most 5 rounds"):
        rounds.RoundsPlan(_recipe({BOX: 7, DRAWER: 5}), tmp_path, 6)


def _results(successes: int, trials: int, judged: bool = True) -> dict:
    r = {"trials": trials, "successes": successes, "success_rate": successes / trials,
         "success_ci95": [0.25, 0.95], "planning_time_s": {"median": 0.5, "p90": 0.9}}
    if judged:
        r["judged"] = {"trusted_and_wrong_rate": 0.125, "trusted_and_wrong_ci95": [0.02, 0.47]}
    return r


def test_a_curve_row_per_task_and_method_carries_the_budget_and_the_judged_rate():
    results = {BOX: {"ours": _results(3, 4), "simulator-only": _results(1, 4, judged=False)},
               DRAWER: {"ours": _results(4, 4)}}
    rows = curve.point_rows(results, {BOX: 5, DRAWER: 3}, collection="rounds", round=1)
    assert [(r["task"], r["method"]) for r in rows] == [(BOX, "ours"), (BOX, "simulator-only"), (DRAWER, "ours")]
    assert rows[0] == {"collection": "rounds", "round": 1, "episodes": {BOX: 5, DRAWER: 3}, "total_episodes": 8,
                       "task": BOX, "method": "ours", "trials": 4, "successes": 3, "success_rate": 0.75,
                       "success_ci95": [0.25, 0.95], "trusted_and_wrong_rate": 0.125,
                       "trusted_and_wrong_ci95": [0.02, 0.47], "planning_time_s_median": 0.5}
    assert rows[1]["trusted_and_wrong_rate"] is None and rows[1]["trusted_and_wrong_ci95"] is None


def test_a_finished_round_is_read_only_as_the_round_and_budget_expected_of_it(tmp_path):
    budget = {BOX: 5, DRAWER: 3}
    info = {"round": 1, "episodes": budget,
            "splits": {"train": ["b/episode_000000"], "val": ["b/episode_000001"], "test": []},
            "rows": curve.point_rows({BOX: {"ours": _results(3, 4)}}, budget, collection="rounds", round=1)}
    path = tmp_path / rounds.ROUND_FILE
    path.write_text(json.dumps(info))
    assert rounds.read_round(path, 1, budget) == info
    with pytest.raises(UserError) as e:
        rounds.read_round(path, 2, budget)
    assert str(e.value) == (f"{path} holds round 1 on {budget} episodes, not round 2 on {budget} episodes: another recipe's "
                            f"rounds; choose another --out, or delete {path} to run that round again")
    with pytest.raises(UserError, match="holds round 1 on .* episodes, not round 1 on"):
        rounds.read_round(path, 1, {BOX: 5, DRAWER: 4})


# --- the learning curve's points ------------------------------------------------------------------

def test_curve_points_are_sorted_shares_of_every_task_with_two_episodes_at_least():
    points = curve.curve_points(_recipe({BOX: 12, DRAWER: 5}), (1.0, 0.1, 0.5))
    assert [p.fraction for p in points] == [0.1, 0.5, 1.0]
    # round(1.2) = 1 and round(0.5) = 0 are raised to 2; round(2.5) = 2 (to even)
    assert [p.episodes for p in points] == [{BOX: 2, DRAWER: 2}, {BOX: 6, DRAWER: 2}, {BOX: 12, DRAWER: 5}]
    assert [p.name for p in points] == ["size_2_2", "size_6_2", "size_12_5"]


def test_an_episodes_number_is_read_after_the_last_underscore():
    assert curve.episode_number("rod-in-box/episode_000012") == 12
    assert curve.episode_number("my_run_3/episode_000104") == 104
    assert curve.episode_index(EpisodeTransitions("a_b/episode_000004", BOX)) == 4


def _point(task, series, total, rate, ci=(0.1, 0.9), tw=0.05):
    return {"task": task, "collection": series, "total_episodes": total, "success_rate": rate,
            "success_ci95": list(ci) if ci else None, "trusted_and_wrong_rate": tw,
            "trusted_and_wrong_ci95": [0.0, 0.2] if tw is not None and ci else None}


@pytest.fixture
def drawn(monkeypatch):
    figures = []
    monkeypatch.setattr(curve, "save_figure", lambda fig, path: figures.append((fig, path)))
    return figures


def test_the_curve_plot_has_a_panel_per_task_and_metric_and_a_line_per_series(drawn, tmp_path):
    rows = [_point(BOX, "rounds", 20, 0.8), _point(BOX, "rounds", 10, 0.6, tw=None),
            _point(BOX, "one-shot", 10, 0.5), _point(BOX, "one-shot", 20, 0.7),
            _point(DRAWER, "rounds", 10, 0.9, ci=None), _point(DRAWER, "rounds", 30, 1.0, ci=None)]
    path = tmp_path / "new" / "rounds.png"
    curve.plot_curve(rows, path, series="collection", trusted_and_wrong=True)
    (fig, saved), = drawn
    assert saved == path and path.parent.is_dir()
    assert tuple(fig.get_size_inches()) == pytest.approx((9.6, 7.2))
    box, drawer, box_tw, drawer_tw = fig.axes
    assert [a.get_title() for a in fig.axes] == [BOX, DRAWER, BOX, DRAWER]
    assert box.get_ylabel() == "success rate (95 % Wilson)" and box_tw.get_ylabel() == "trusted and wrong (95 % Wilson)"
    assert box.get_xlabel() == "training episodes (both tasks)"
    assert box.get_ylim() == (0, 1.05) and box_tw.get_ylim()[1] != 1.05
    # series in sorted order, side by side by 1.5 % of the x range, each with its own marker and line
    one_shot, in_rounds = box.containers
    assert box.get_legend_handles_labels()[1] == ["one-shot", "rounds"]
    line = one_shot.lines[0]
    assert list(line.get_xdata()) == pytest.approx([9.925, 19.925]) and list(line.get_ydata()) == [0.5, 0.7]
    assert (line.get_marker(), line.get_linestyle()) == ("o", "-")
    line = in_rounds.lines[0]
    assert list(line.get_xdata()) == pytest.approx([10.075, 20.075]) and list(line.get_ydata()) == [0.6, 0.8]
    assert (line.get_marker(), line.get_linestyle()) == ("s", "--")
    bars = np.array(one_shot.lines[2][0].get_segments())
    np.testing.assert_allclose(bars, [[[9.925, 0.1], [9.925, 0.9]], [[19.925, 0.1], [19.925, 0.9]]])
    # a row without the rate is left out of its panel; rows without intervals are drawn without bars
    tw_one_shot, tw_rounds = box_tw.containers
    assert list(tw_one_shot.lines[0].get_xdata()) == pytest.approx([9.925, 19.925])
    assert list(tw_rounds.lines[0].get_xdata()) == pytest.approx([20.075])
    (alone,) = drawer.containers
    assert not alone.has_yerr and list(alone.lines[0].get_xdata()) == [10, 30]  # one series: not moved
    curve.plot_curve(rows, tmp_path / "curve.png", series="collection")
    fig, _ = drawn[1]
    assert len(fig.axes) == 2 and tuple(fig.get_size_inches()) == pytest.approx((9.6, 3.6))
    # one task, both series at one budget: 1.5 % of one episode apart
    curve.plot_curve([_point(BOX, "rounds", 8, 0.5), _point(BOX, "one-shot", 8, 0.5)], tmp_path / "one.png",
                     series="collection")
    fig, _ = drawn[2]
    assert tuple(fig.get_size_inches()) == pytest.approx((4.8, 3.6))
    assert [list(c.lines[0].get_xdata()) for c in fig.axes[0].containers] == [[7.9925], [8.0075]]


# --- the labels each round's episodes gave ---------------------------------------------------------

def _episodes(wrong: dict[str, set[int]], counts: dict[str, int]) -> list[EpisodeTransitions]:
    """Episodes `<task>/episode_<n>` of four transitions (pick, lift-and-drop, pick, lift-and-drop),
    the pick-and-place model's first pick prediction off by 0.3 m in the episodes `wrong` names."""
    out = []
    for t, task in enumerate((BOX, DRAWER)):
        for n in range(counts.get(task, 0)):
            ep = make_episode(100 * t + n, task)
            if n in wrong.get(task, ()):
                (p,) = [p for p in ep.transitions[0].predictions if p.model == PICK_MODEL]
                p.predicted[ROD0.start] += 0.3
            out.append(EpisodeTransitions(f"{task}/episode_{n:06d}", task, ep.transitions))
    return out


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    eps = _episodes({BOX: {1, 3, 4}, DRAWER: {2}}, {BOX: 7, DRAWER: 4})
    build_tables(eps, data, AugmentConfig(seed=1, n_noise=2))  # noisy and swapped copies label nothing new
    return data


def test_the_built_tables_hold_the_wrong_labels_set_by_hand(labelled):
    table = load_table(labelled, f"pick__{PICK_MODEL}")
    observed = table[table["augmentation"] == "none"]
    assert len(table) > len(observed)
    assert sorted(observed[observed["wrong"]]["source_episode"]) == [
        f"{BOX}/episode_000001", f"{BOX}/episode_000003", f"{BOX}/episode_000004", f"{DRAWER}/episode_000002"]


def test_each_rounds_labels_count_its_episodes_observed_transitions(labelled):
    firsts = {BOX: [0, 3, 5, 6], DRAWER: [0, 2, 3, 4]}  # box episode 6 is in no round
    got = round_labels(labelled, firsts, "rounds")
    wrong = {(BOX, 0): 1, (BOX, 1): 2, (DRAWER, 1): 1}  # episodes 1; 3, 4; and the drawer's 2
    per_episode = 2  # each episode has two transitions of each skill, each labelling every model
    expected = [{"collection": "rounds", "task": task, "skill": skill, "model": model, "round": k,
                 "labels": per_episode * (firsts[task][k + 1] - firsts[task][k]),
                 "wrong": wrong.get((task, k), 0) if (skill, model) == ("pick", PICK_MODEL) else 0}
                for skill, model in sorted((s, m) for s in ("lift-and-drop", "pick") for m in (PICK_MODEL, "simulator"))
                for task in (BOX, DRAWER) for k in range(3)]
    assert got == expected
    only_box = round_labels(labelled, {BOX: [0, 7]}, "one-shot")  # a task the bounds do not name is left out
    assert {(r["task"], r["collection"], r["labels"]) for r in only_box} == {(BOX, "one-shot", 14)}
    assert [r["wrong"] for r in only_box if (r["skill"], r["model"]) == ("pick", PICK_MODEL)] == [3]


def test_the_rounds_labels_come_from_the_last_rounds_data_and_one_shots_of_the_same_budget(labelled, tmp_path):
    import shutil

    plan = rounds.RoundsPlan(_recipe({BOX: 7, DRAWER: 4}), tmp_path, 3)
    shutil.copytree(labelled, plan.layout(2).data)
    shutil.copytree(labelled, plan.one_shot_layout(2).data)
    firsts = {BOX: [0, 3, 5, 7], DRAWER: [0, 2, 3, 4]}
    in_rounds = round_labels(labelled, firsts, "rounds")
    assert rounds._labels(plan, one_shot=False) == in_rounds
    assert rounds._labels(plan, one_shot=True) == in_rounds + round_labels(labelled, firsts, "one-shot")
    two = rounds.RoundsPlan(_recipe({BOX: 7, DRAWER: 4}), tmp_path / "two", 2)
    shutil.copytree(labelled, two.layout(1).data)
    shutil.copytree(labelled, two.one_shot_layout(1).data)
    halves = {BOX: [0, 4, 7], DRAWER: [0, 2, 4]}
    assert rounds._labels(two, one_shot=True) == (round_labels(labelled, halves, "rounds")
                                                  + round_labels(labelled, halves, "one-shot"))
    single = rounds.RoundsPlan(_recipe({BOX: 7, DRAWER: 4}), tmp_path / "single", 1)
    shutil.copytree(labelled, single.layout(0).data)
    assert rounds._labels(single, one_shot=True) == round_labels(labelled, {BOX: [0, 7], DRAWER: [0, 4]}, "rounds")


def _label(collection, round, wrong, labels, model="simulator"):
    return {"collection": collection, "task": BOX, "skill": "pick", "model": model, "round": round,
            "labels": labels, "wrong": wrong}


LABELS = [_label("rounds", 0, 1, 6), _label("rounds", 1, 0, 4), _label("one-shot", 0, 1, 6),
          _label("rounds", 0, 2, 6, model=PICK_MODEL)]
LABEL_LINES = ["| task | skill | model | collection | round 0 | round 1 |", "|---|---|---|---|---|---|",
               f"| {BOX} | pick | {PICK_MODEL} | rounds | 2/6 | - |",
               f"| {BOX} | pick | simulator | one-shot | 1/6 | - |",
               f"| {BOX} | pick | simulator | rounds | 1/6 | 0/4 |"]


def test_the_labels_table_has_a_row_per_pair_and_collection_and_a_column_per_round():
    assert labels_table(LABELS) == LABEL_LINES
    assert labels_table([]) == []


# --- report.md -------------------------------------------------------------------------------------

def _row(collection, round, total, successes, tw, task=BOX):
    return {"collection": collection, "round": round, "total_episodes": total, "task": task, "trials": 4,
            "successes": successes, "success_ci95": [0.3, 0.95], "trusted_and_wrong_rate": tw,
            "planning_time_s_median": 0.25}


SUMMARY = {
    "recipe": "paper", "rounds": 2, "explore_band": 0.5, "explore": "widen", "committee": 1,
    "methods": {BOX: ["ours"], DRAWER: ["ours", "analytical-only"]}, "per_task_mdes": False,
    "points": [_row("rounds", 1, 20, 4, 0.0), _row("one-shot", 1, 20, 3, 0.125), _row("rounds", 0, 10, 2, None),
               _row("rounds", 0, 10, 3, 0.5, task=DRAWER)],
    "paired": [{"round": 1, "task": BOX, "trials": 4, "successes": [3, 4], "success_p": 0.5,
                "trusted_and_wrong": [2, 0], "executed_steps": [10, 12], "trusted_and_wrong_avoidable": [1, 0],
                "trusted_and_wrong_p": 0.4848}],
    "labels": LABELS,
}


def test_the_rounds_report_by_hand():
    lines = rounds.rounds_report(SUMMARY).split("\n")
    assert lines[0] == "# Collection in rounds: recipe paper, 2 rounds, exploration band 0.5 (widen)"
    assert lines[2] == (f"Later rounds planned by {BOX}: ours; {DRAWER}: ours, analytical-only (in rotation). "
                        "MDEs: one per skill and model, pooled over the tasks (the paper's).")
    table = [line for line in lines if line.startswith("| ") and line.count("|") == 9]
    assert table[1:] == [  # by task, then collection, then budget
        f"| one-shot | 1 | 20 | {BOX} | 3/4 | [0.30, 0.95] | 0.125 | 0.250 |",
        f"| rounds | 0 | 10 | {BOX} | 2/4 | [0.30, 0.95] | - | 0.250 |",
        f"| rounds | 1 | 20 | {BOX} | 4/4 | [0.30, 0.95] | 0.000 | 0.250 |",
        f"| rounds | 0 | 10 | {DRAWER} | 3/4 | [0.30, 0.95] | 0.500 | 0.250 |"]
    at = lines.index("## Rounds against one-shot collection, trial by trial")
    assert lines[at + 6] == f"| 1 | {BOX} | 4 | 3 | 4 | 0.5 | 2/10 (1) | 0/12 (0) | 0.48 |"
    at = lines.index("## Labels the episodes of each round gave")
    assert lines[at + 4:at + 4 + len(LABEL_LINES)] == LABEL_LINES
    assert lines[-2:] == ["Plot: `rounds.png`.", ""]


def test_the_rounds_report_names_a_committee_and_per_task_mdes_and_leaves_out_empty_sections():
    lean = {**SUMMARY, "committee": 2, "explore": "disagreement", "per_task_mdes": True, "paired": [], "labels": [],
            "points": [{k: v for k, v in SUMMARY["points"][0].items() if k != "round"}]}
    text = rounds.rounds_report(lean)
    assert text.startswith("# Collection in rounds: recipe paper, 2 rounds, exploration by the disagreement of a "
                           "committee of 2 MDE sets\n")
    assert "MDEs: one per task, skill and model." in text
    assert f"| rounds | - | 20 | {BOX} | 4/4 |" in text  # a row written before rounds were numbered
    assert "## Rounds against one-shot" not in text and "## Labels" not in text
    older = {k: v for k, v in SUMMARY.items() if k not in ("committee", "per_task_mdes")}
    assert rounds.rounds_report(older).startswith("# Collection in rounds: recipe paper, 2 rounds, exploration band")


# --- the order of the rounds: each stage recorded, not run ---------------------------------------

class _Stages:
    """Stand-ins for collection, training and learn-and-evaluate that record what the rounds ask of them
    and write only the directories the next requests check for."""

    def __init__(self, monkeypatch):
        self.collected, self.committees, self.learned, self.labelled, self.plotted = [], [], [], [], []
        monkeypatch.setattr(rounds, "collect", lambda req, progress: self.collected.append(req))
        monkeypatch.setattr(rounds, "train_all", self._train)
        monkeypatch.setattr(rounds, "_learn_and_eval", self._learn)
        monkeypatch.setattr(rounds, "round_labels", self._labels)
        monkeypatch.setattr(rounds, "read_trials", lambda d: d)
        monkeypatch.setattr(rounds, "compare_trials", lambda a, b: [{"a": str(a), "b": str(b)}])
        monkeypatch.setattr(rounds, "rounds_report", lambda summary: "report")
        monkeypatch.setattr(rounds, "plot_curve", lambda rows, path, **how: self.plotted.append((rows, path, how)))

    def _train(self, data, out, seed, config, plots):
        self.committees.append((data, out, seed, plots))
        out.mkdir(parents=True)
        (out / rounds.METRICS_FILE).write_text("{}")

    def _learn(self, plan, root, runs, pinned, keep, workers, progress, say):
        kept = None if keep is None else {
            t: [n for n in range(9) if keep(EpisodeTransitions(f"{t}/episode_{n:06d}", t))] for t in plan.tasks}
        self.learned.append((root, runs, pinned, kept))
        (root / "mdes").mkdir(parents=True)
        k = int(root.name.removeprefix("ROUND_")) if root.name.startswith("ROUND_") else None
        splits = {"train": [], "val": [], "test": []}
        for t in plan.tasks if k is not None else ():  # every episode so far, even numbers train, odd validate
            for n in range(plan.first(t, k + 1)):
                splits["val" if n % 2 else "train"].append(f"{t}/episode_{n:06d}")
        return {"splits": splits}, {t: {"ours": _results(3, 4)} for t in plan.tasks}

    def _labels(self, data_dir, firsts, collection):
        self.labelled.append((data_dir, firsts, collection))
        return [{"collection": collection}]


def test_rounds_ask_each_stage_for_their_share_and_resume_after_the_last_finished_round(tmp_path, monkeypatch):
    stages = _Stages(monkeypatch)
    recipe = _recipe({BOX: 7, DRAWER: 5}, explore="disagreement", committee=3,
                     methods={DRAWER: ["ours", "analytical-only"]})
    out = tmp_path / "out"
    plan = rounds.RoundsPlan(recipe, out, 3)
    said: list[str] = []
    summary = rounds.reproduce_rounds(recipe, out, 3, one_shot=True, workers=2, say=said.append)

    asked = [(r.run_dir, r.task, r.episodes, r.first_index, r.rotation, r.mdes_dir, r.explore, r.committee, r.round,
              r.workers) for r in stages.collected]
    rnd = [plan.layout(k) for k in range(3)]
    assert asked == [
        (rnd[0].run(BOX), BOX, 3, 0, None, None, "disagreement", (), 0, 2),
        (rnd[0].run(DRAWER), DRAWER, 2, 0, None, None, "disagreement", (), 0, 2),
        (rnd[1].run(BOX), BOX, 2, 3, ("ours",), rnd[0].mdes, "disagreement", tuple(plan.committee(0)), 1, 2),
        (rnd[1].run(DRAWER), DRAWER, 2, 2, ("ours", "analytical-only"), rnd[0].mdes, "disagreement",
         tuple(plan.committee(0)), 1, 2),
        (rnd[2].run(BOX), BOX, 2, 5, ("ours",), rnd[1].mdes, "disagreement", tuple(plan.committee(1)), 2, 2),
        (rnd[2].run(DRAWER), DRAWER, 1, 4, ("ours", "analytical-only"), rnd[1].mdes, "disagreement",
         tuple(plan.committee(1)), 2, 2),
        # one shot: the rest of each budget by the recipe's rotation, numbered after round 0's episodes
        (out / "ONE_SHOT/runs" / BOX, BOX, 4, 3, None, None, "widen", (), None, 2),
        (out / "ONE_SHOT/runs" / DRAWER, DRAWER, 3, 2, None, None, "widen", (), None, 2)]
    assert [r.explore_band for r in stages.collected] == [0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0]
    # the committee of round k is trained on round k's tables just before round k + 1 needs it; the last
    # round's never is
    assert stages.committees == [(rnd[k].data, m, s, False) for k in (0, 1) for m, s in zip(plan.committee(k), (8, 9))]
    runs = [[rnd[j].run(t) for j in range(k + 1) for t in (BOX, DRAWER)] for k in range(3)]
    one_shot_runs = runs[0] + [out / "ONE_SHOT/runs" / BOX, out / "ONE_SHOT/runs" / DRAWER]
    pinned_after = [{f"{t}/episode_{n:06d}": "val" if n % 2 else "train" for t, n in eps} for eps in (
        [(BOX, n) for n in range(3)] + [(DRAWER, n) for n in range(2)],
        [(BOX, n) for n in range(5)] + [(DRAWER, n) for n in range(4)])]
    assert stages.learned == [
        (rnd[0].root, runs[0], None, None), (rnd[1].root, runs[1], pinned_after[0], None),
        (rnd[2].root, runs[2], pinned_after[1], None),
        (out / "ONE_SHOT/size_1", one_shot_runs, None, {BOX: [0, 1, 2, 3, 4], DRAWER: [0, 1, 2, 3]}),
        (out / "ONE_SHOT/size_2", one_shot_runs, None, {BOX: list(range(7)), DRAWER: list(range(5))})]
    firsts = {BOX: [0, 3, 5, 7], DRAWER: [0, 2, 4, 5]}
    assert stages.labelled == [(rnd[2].data, firsts, "rounds"), (out / "ONE_SHOT/size_2/data", firsts, "one-shot")]

    budgets = [plan.budget(k) for k in range(3)]
    rows = [(r["collection"], r["round"], r["episodes"], r["task"]) for r in summary["points"]]
    assert rows == [("rounds", k, budgets[k], t) for k in range(3) for t in (BOX, DRAWER)] + [
        ("one-shot", k, budgets[k], t) for k in range(3) for t in (BOX, DRAWER)]
    assert summary["paired"] == [{"a": str(plan.one_shot_layout(k).eval), "b": str(rnd[k].eval), "round": k}
                                 for k in (1, 2)]
    assert {k: summary[k] for k in ("recipe", "seed", "rounds", "explore_band", "explore", "committee", "methods",
                                    "per_task_mdes")} == {
        "recipe": "r", "seed": 7, "rounds": 3, "explore_band": 0.5, "explore": "disagreement", "committee": 3,
        "methods": {BOX: ["ours"], DRAWER: ["ours", "analytical-only"]}, "per_task_mdes": False}
    assert summary["labels"] == [{"collection": "rounds"}, {"collection": "one-shot"}]
    assert json.loads((out / rounds.ROUNDS_FILE).read_text()) == summary
    assert (out / "report.md").read_text() == "report"
    how = {"series": "collection", "trusted_and_wrong": True}
    assert stages.plotted == [(summary["points"], out / "rounds.png", how)]
    assert said[:4] == [f"round 0: collect {BOX}: 3 episodes", f"round 0: collect {DRAWER}: 2 episodes",
                        f"round 0: train on {{'{BOX}': 3, '{DRAWER}': 2}} episodes, evaluate ours",
                        "round 0: train committee member 2 of 3 (seed 8)"]
    assert f"round 1: collect {DRAWER}: 2 episodes, planned by ours, analytical-only in rotation" in said
    for k in range(3):
        info = json.loads((rnd[k].root / rounds.ROUND_FILE).read_text())
        assert (info["round"], info["episodes"]) == (k, budgets[k])

    # a rerun after the last round finished redoes no round; one whose round 2 did not finish redoes round 2
    # alone, its episodes pinned to the splits the finished rounds recorded
    for s in (stages.collected, stages.committees, stages.learned):
        s.clear()
    said.clear()
    again = rounds.reproduce_rounds(recipe, out, 3, workers=2, say=said.append)
    assert stages.collected == stages.committees == stages.learned == []
    assert said == [f"round {k}: done earlier" for k in range(3)]
    assert again["points"] == summary["points"][:6]
    (rnd[2].root / rounds.ROUND_FILE).unlink()
    for path in (rnd[2].mdes, plan.committee(1)[1]):  # the first member of round 1's committee had finished
        shutil.rmtree(path)
    rounds.reproduce_rounds(recipe, out, 3, workers=2)
    assert [(r.round, r.task) for r in stages.collected] == [(2, BOX), (2, DRAWER)]
    assert [c[1] for c in stages.committees] == plan.committee(1)[1:]
    assert stages.learned == [(rnd[2].root, runs[2], pinned_after[1], None)]


def test_a_learning_curve_trains_and_evaluates_each_point_on_its_prefix_of_one_collection(tmp_path, monkeypatch):
    calls: list[tuple] = []

    def prefix(keep) -> dict[str, list[int]]:
        return {t: [n for n in range(14) if keep(EpisodeTransitions(f"{t}/episode_{n:06d}", t))] for t in (BOX, DRAWER)}

    def evaluate(recipe, mdes, out, *, methods, workers, progress, say):
        calls.append(("eval", mdes, out, methods, workers))
        return {BOX: {m: _results(3, 4) for m in methods}}

    monkeypatch.setattr(curve, "collect_stage", lambda recipe, lay, **how: calls.append(("collect", lay.root,
                                                                                          how["workers"])))
    monkeypatch.setattr(curve, "augment_stage", lambda recipe, runs, data, keep: calls.append(("augment", runs, data,
                                                                                               prefix(keep))))
    monkeypatch.setattr(curve, "train_stage", lambda recipe, data, mdes: calls.append(("train", data, mdes)))
    monkeypatch.setattr(curve, "eval_stage", evaluate)
    monkeypatch.setattr(curve, "plot_curve", lambda rows, path: calls.append(("plot", path)))
    plain = curve.CurveRequest(_recipe({BOX: 12, DRAWER: 5}), tmp_path)  # the request alone: the whole budget, ours
    assert (plain.fractions, plain.methods, plain.workers) == ((1.0,), ("ours",), 1)
    req = curve.CurveRequest(_recipe({BOX: 12, DRAWER: 5}), tmp_path, "1,0.5", "ours,simulator-only", 2)
    said: list[str] = []
    got = curve.learning_curve(req, say=said.append)

    runs = [tmp_path / "runs" / BOX, tmp_path / "runs" / DRAWER]
    half, full = tmp_path / "size_6_2", tmp_path / "size_12_5"
    methods = ("ours", "simulator-only")
    assert calls == [
        ("collect", tmp_path, 2),
        ("augment", runs, half / "data", {BOX: list(range(6)), DRAWER: [0, 1]}),
        ("train", half / "data", half / "mdes"), ("eval", half / "mdes", half / "eval", methods, 2),
        ("augment", runs, full / "data", {BOX: list(range(12)), DRAWER: list(range(5))}),
        ("train", full / "data", full / "mdes"), ("eval", full / "mdes", full / "eval", methods, 2),
        ("plot", tmp_path / "curve.png")]
    assert said == [f"size_6_2: {{'{BOX}': 6, '{DRAWER}': 2}} episodes",
                    f"size_12_5: {{'{BOX}': 12, '{DRAWER}': 5}} episodes"]
    assert [(r["fraction"], r["episodes"], r["method"]) for r in got["points"]] == [
        (f, n, m) for f, n in ((0.5, {BOX: 6, DRAWER: 2}), (1.0, {BOX: 12, DRAWER: 5})) for m in methods]
    assert (got["recipe"], got["seed"]) == ("r", 7)
    assert json.loads((tmp_path / curve.CURVE_FILE).read_text()) == got


def test_a_rerun_with_other_fractions_adds_its_points_to_the_curve_and_makes_again_those_it_repeats(
        tmp_path, monkeypatch):
    successes = iter(range(1, 10))  # each evaluation its own count, to tell the points' rows apart

    def evaluate(recipe, mdes, out, *, methods, workers, progress, say):
        return {BOX: {m: _results(next(successes), 9) for m in methods}}

    for stage in ("collect_stage", "augment_stage", "train_stage"):
        monkeypatch.setattr(curve, stage, lambda *a, **k: None)
    monkeypatch.setattr(curve, "eval_stage", evaluate)
    monkeypatch.setattr(curve, "plot_curve", lambda rows, path: None)
    recipe = _recipe({BOX: 12, DRAWER: 5})
    curve.learning_curve(curve.CurveRequest(recipe, tmp_path, "0.5,1"))
    got = curve.learning_curve(curve.CurveRequest(recipe, tmp_path, "0.25,1"))
    assert [(r["fraction"], r["total_episodes"], r["successes"]) for r in got["points"]] == [
        (0.25, 5, 3), (0.5, 8, 1), (1.0, 17, 4)]  # 0.5 kept from the first call, 1 made again
    assert json.loads((tmp_path / curve.CURVE_FILE).read_text()) == got
    collected: list = []
    monkeypatch.setattr(curve, "collect_stage", lambda *a, **k: collected.append(a))
    for damage in ("{", json.dumps({**got, "points": [{**got["points"][0], "fraction": 0}]})):
        (tmp_path / curve.CURVE_FILE).write_text(damage)
        with pytest.raises(UserError, match="curve.json.*delete .*curve.json; a rerun makes it again"):
            curve.learning_curve(curve.CurveRequest(recipe, tmp_path, "1"))
    assert collected == []  # refused before any stage ran
