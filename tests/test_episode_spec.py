"""An episode job's record of itself (pipeline.collect.episode): what a round adds to the manifest and
the metadata, and which finished episode file a resume adopts in place of collecting it again."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from test_view import make_episode
from world_helpers import START, StandInWorld

from pipeline.collect.episode import EpisodeSpec, adopted_entry
from planner.digest import sha256_file
from planner.planning import PlannerSettings, PlanOutcome
from planner.search import SearchResult, SearchStats
from planner.state import State

TASK = "rod-in-box"
SETTINGS = PlannerSettings(timeout_s=20.0, max_expansions=300)
ONE_SHOT = EpisodeSpec(run_dir="RUN", index=3, task=TASK, seed=1234, method="simulator-only", planner=SETTINGS,
                       base_seed=7, recipe="small")
ROUND = replace(ONE_SHOT, method="ours", mdes_dir="MDES/ROUND_0", explore_band=0.25, round=1)
STATS = {"stop_reason": "goal", "cost": 12.5, "stats": {"planning_time_s": 0.123456, "expansions": 9}}


def test_a_one_shot_episode_records_no_round():
    assert ONE_SHOT.extra == {} and ONE_SHOT.file == "episodes/episode_000003.mcap"


def test_a_round_records_its_mdes_and_an_exploration_rule_only_when_it_explores():
    assert ROUND.extra == {"round": 1, "mdes": "MDES/ROUND_0", "explore_band": 0.25, "explore": "widen"}
    plain = replace(ROUND, explore_band=0.0)
    assert plain.extra == {"round": 1, "mdes": "MDES/ROUND_0", "explore_band": 0.0}
    assert replace(ROUND, round=0, mdes_dir=None, explore_band=0.0).extra == {"round": 0, "mdes": None,
                                                                              "explore_band": 0.0}
    committee = replace(plain, explore="disagreement", committee=("MDES/ROUND_0_seed1", "MDES/ROUND_0_seed2"))
    assert committee.extra == {"round": 1, "mdes": "MDES/ROUND_0", "explore_band": 0.0, "explore": "disagreement",
                               "committee": ["MDES/ROUND_0_seed1", "MDES/ROUND_0_seed2"]}


def metadata_of(spec: EpisodeSpec, **changes) -> dict:
    """What collection writes into the spec's episode file, with `changes` (None drops a key)."""
    meta = {"task": spec.task, "seed": spec.seed, "episode": spec.index, "base_seed": spec.base_seed,
            "recipe": spec.recipe, "planner": spec.method, "planner_settings": asdict(spec.planner),
            "package_version": "0.1.0", "plan_found": True, "goal_reached": True, "stop_reason": "goal",
            **spec.extra}
    meta.update(changes)
    return {k: v for k, v in meta.items() if v is not None}


def episode_of(tmp_path: Path, spec: EpisodeSpec, stats: dict = STATS, **changes) -> Path:
    path = tmp_path / spec.file
    path.parent.mkdir(parents=True, exist_ok=True)
    make_episode(path, spec.task, metadata=metadata_of(spec, **changes), stats=stats)
    return path


@pytest.mark.parametrize("spec", [ONE_SHOT, ROUND], ids=["one-shot", "round"])
def test_a_file_the_spec_would_write_is_adopted_with_the_entry_collection_gives_it(tmp_path, spec):
    path = episode_of(tmp_path, spec)
    assert adopted_entry(spec, path) == {
        "episode": 3, "file": "episodes/episode_000003.mcap", "task": TASK, "seed": 1234, "planner": spec.method,
        "n_transitions": 2, "plan_found": True, "goal_reached": True, "sha256": sha256_file(path),
        "stop_reason": "goal", "planning_time_s": 0.1235, "skills": ["pick", "lift-and-drop"], **spec.extra}


@pytest.mark.parametrize("changes", [
    {"task": "rod-in-drawer"}, {"seed": 1235}, {"episode": 4}, {"base_seed": 8}, {"recipe": "paper"},
    {"planner": "one-queue"}, {"planner_settings": asdict(replace(SETTINGS, max_expansions=301))},
    {"task": None}, {"planner_settings": None},
], ids=lambda c: "-".join(f"{k}={'gone' if v is None else v}" for k, v in c.items()))
def test_a_file_of_another_episode_is_not_adopted(tmp_path, changes):
    assert adopted_entry(ONE_SHOT, episode_of(tmp_path, ONE_SHOT, **changes)) is None


@pytest.mark.parametrize("changes", [
    {"round": 2}, {"mdes": "MDES/ROUND_1"}, {"explore_band": 0.5}, {"explore": "boundary"}, {"explore": None},
    {"round": None},
], ids=lambda c: "-".join(f"{k}={'gone' if v is None else v}" for k, v in c.items()))
def test_a_file_of_another_round_or_rule_is_not_adopted(tmp_path, changes):
    assert adopted_entry(ROUND, episode_of(tmp_path, ROUND, **changes)) is None


@pytest.mark.parametrize("key", ["round", "mdes", "explore_band", "explore", "committee"])
def test_a_rounds_episode_is_no_one_shot_episode(tmp_path, key):
    assert adopted_entry(ONE_SHOT, episode_of(tmp_path, ONE_SHOT, **{key: 0})) is None


def test_a_file_without_a_goal_verdict_or_plan_statistics_or_that_does_not_read_is_not_adopted(tmp_path):
    assert adopted_entry(ONE_SHOT, episode_of(tmp_path, ONE_SHOT, goal_reached=None)) is None
    path = episode_of(tmp_path, ONE_SHOT, stats={"stop_reason": "goal"})
    assert adopted_entry(ONE_SHOT, path) is None
    path = episode_of(tmp_path, ONE_SHOT, stats={**STATS, "stats": {"planning_time_s": -1.0}})
    assert adopted_entry(ONE_SHOT, path) is None
    path = episode_of(tmp_path, ONE_SHOT)
    path.write_bytes(path.read_bytes()[:-100])  # cut: no summary, no footer
    assert adopted_entry(ONE_SHOT, path) is None
    assert adopted_entry(ONE_SHOT, tmp_path / "episodes" / "episode_000099.mcap") is None  # no such file


def test_a_failed_episode_is_adopted_as_failed(tmp_path):
    path = episode_of(tmp_path, ONE_SHOT, goal_reached=False, stats={**STATS, "stop_reason": "timeout"})
    entry = adopted_entry(ONE_SHOT, path)
    assert (entry["goal_reached"], entry["stop_reason"], entry["plan_found"]) == (False, "timeout", True)


def fake_collection(monkeypatch, planned: list) -> None:
    """collect_episode with the world and the planner replaced: the search finds no plan in 0.123456 s;
    the clock reads 10.0 s at the start and 12.3456 s at the end."""
    from pipeline.collect import episode

    def plan(world, task, start, method, pool, pre, settings, seed):
        assert world.record and world.resets == [(task.name, seed)] and start is START  # collection keeps frames
        planned.append((method, pre, settings, seed))
        stats = SearchStats(expansions={"anchor": 4}, model_evals={}, planning_time_s=0.123456)
        return PlanOutcome(SearchResult(method, False, "timeout", [], None, stats), None)

    monkeypatch.setattr(episode, "PybulletWorld", StandInWorld)
    monkeypatch.setattr(episode, "plan_and_execute", plan)
    monkeypatch.setattr(episode, "package_version", lambda: "9.9.9")
    monkeypatch.setattr(episode, "time", SimpleNamespace(perf_counter=iter([10.0, 12.3456]).__next__))


@pytest.mark.parametrize("spec", [ONE_SHOT, replace(ROUND, mdes_dir=None, explore_band=0.0, round=0)],
                         ids=["one-shot", "round-0"])
def test_an_episode_file_records_what_planned_it_and_is_adopted_as_collection_listed_it(tmp_path, monkeypatch,
                                                                                       spec):
    from pipeline.collect.episode import _collect_episode
    from pipeline.runs.reader import read_episode

    planned: list = []
    fake_collection(monkeypatch, planned)
    spec = replace(spec, run_dir=str(tmp_path))
    entry = _collect_episode(spec, pool=None)
    assert planned == [(spec.method, None, SETTINGS, 1234)]
    path = tmp_path / spec.file
    assert entry == {"episode": 3, "file": spec.file, "task": TASK, "seed": 1234, "planner": spec.method,
                     "n_transitions": 0, "plan_found": False, "goal_reached": False, "sha256": sha256_file(path),
                     "stop_reason": "timeout", "planning_time_s": 0.1235, "wall_time_s": 2.346, "skills": [],
                     **spec.extra}
    meta = read_episode(path).metadata
    assert {k: meta[k] for k in metadata_of(spec)} == metadata_of(
        spec, plan_found=False, goal_reached=False, stop_reason="timeout", package_version="9.9.9")
    assert meta["world_profile"] == {"name": "stand-in"}
    assert adopted_entry(spec, path) == {k: v for k, v in entry.items() if k != "wall_time_s"}


def test_an_episode_plans_with_its_mdes_as_its_round_says(tmp_path, monkeypatch):
    from mde_helpers import write_hand_mdes

    from pipeline.collect import episode
    from planner.mde import Committee, MDESet

    for name in ("A", "B", "C"):
        write_hand_mdes(tmp_path / name, TASK)
    a, b, c = (str(tmp_path / name) for name in ("A", "B", "C"))
    planned: list = []
    monkeypatch.setattr(episode, "_MDES", {})
    base = EpisodeSpec(run_dir=str(tmp_path / "RUN"), index=3, task=TASK, seed=1234, method="ours", planner=SETTINGS,
                       base_seed=7, recipe="small", mdes_dir=a, round=1)  # no exploration unless asked
    for spec in (base, replace(base, explore_band=0.25), replace(base, explore="boundary", explore_band=0.25),
                 replace(base, explore="disagreement", committee=(b, c))):
        fake_collection(monkeypatch, planned)
        episode._collect_episode(spec, pool=None)
    loaded = episode.load_mdes(a, TASK)
    assert isinstance(loaded, MDESet) and episode.load_mdes(a, TASK) is loaded  # loaded once per process
    plain, widened, boundary, committee = (pre for _, pre, _, _ in planned)
    assert plain is loaded
    assert widened.dmax == {k: 1.25 * v for k, v in loaded.dmax.items()} and not widened.floor
    assert boundary.floor == {k: 0.75 * v for k, v in loaded.dmax.items()}
    assert isinstance(committee, Committee)
    assert committee.members == (loaded, episode.load_mdes(b, TASK), episode.load_mdes(c, TASK))
    assert episode.load_mdes(None, TASK) is None


def test_every_model_predicts_from_the_same_observed_start_and_is_measured_against_the_observed_end(monkeypatch):
    from pipeline.collect import episode
    from planner.tasks import Task

    before = START
    moved = before.vec.copy()
    moved[0:3] = [0.5, 0.12, 0.0265]
    after = State(moved)
    asked = []

    class Model:
        def __init__(self, name):
            self.name = name

        def predict_batch(self, skill, states, params):
            asked.append((self.name, skill, states.tolist(), params.tolist()))
            out = after.vec.copy()
            out[0] += 0.01 if self.name == "simulator" else 0.05  # the hand 1 or 5 cm off
            return out[None]

    clock = iter([1.0, 1.25, 2.0, 2.5])
    monkeypatch.setattr(episode, "time", SimpleNamespace(perf_counter=clock.__next__))
    params = np.array([0.5, 0.12, 0.0265, 0.3])
    preds = episode.predict_all(SimpleNamespace(get=Model), Task(TASK), "pick", before, params, after)
    assert asked == [(m, "pick", [before.vec.tolist()], [params.tolist()]) for m in ("simulator",
                                                                                      "analytical-pick-place")]
    assert [(p.model, round(p.deviation, 9), p.compute_time_s) for p in preds] == [
        ("simulator", 0.01, 0.25), ("analytical-pick-place", 0.05, 0.5)]
    np.testing.assert_array_equal(preds[1].predicted, after.vec + np.eye(len(after.vec))[0] * 0.05)
