"""`pipe inspect`'s summary worked by hand: episodes, goals and transitions counted, per skill and model
the recorded deviations and compute times averaged, the judge's contact deviation, wrong-support
rate and wrong rate; unreadable files listed, a run's manifest problems named; fingerprints that
ignore wall-clock time and nothing else."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_door import make_run
from test_view import DT, N_FRAMES, make_frames

import planner.constants as C
from pipeline.inspect import TIMING_KEYS, episode_content, episode_fingerprint, inspect_path
from pipeline.runs.format import EpisodeFileError
from pipeline.runs.manifest import MANIFEST
from pipeline.runs.schemas import episode_file
from pipeline.runs.writer import write_episode
from planner.deviation import SUPPORTS, supports
from planner.errors import UserError
from planner.records import ModelPrediction, PlanRecord, PlanStep, Transition
from planner.state import ROD0, ROD1, State

TASK = "rod-in-box"
SIM, ANA = "simulator", "analytical-pick-place"
BOX_Z = C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2  # a rod lying flat on the box floor
ROD1_POSE = [0.3, 0.15, 0.0115, -0.2]
S0 = State.from_parts([0.4, 0.0, 0.25, 0.0], [0.5, 0.12, 0.0115, 0.3], ROD1_POSE, 0.07).vec  # both rods on the floor
S1 = State.from_parts([0.5, 0.12, 0.0115, 0.3], [0.5, 0.12, 0.0115, 0.3], ROD1_POSE, 0.02).vec  # rod0 in the hand
S2 = State.from_parts([*C.BOX_CENTER, 0.2, 0.0], [*C.BOX_CENTER, BOX_Z, 0.0], ROD1_POSE, 0.07).vec  # rod0 in the box
ROD1_X = ROD1.start  # rod1's x in the state


def moved(state: np.ndarray, index: int, by: float) -> np.ndarray:
    out = state.copy()
    out[index] += by
    return out


# rod0 dropped on the floor beside the box instead of into it: one rod on the wrong support
MISSED = State.from_parts([*C.BOX_CENTER, 0.2, 0.0], [C.BOX_CENTER[0], 0.0, 0.0115, 0.0], ROD1_POSE, 0.07).vec
MISSED_PAPER = 0.5 * float(np.linalg.norm(MISSED[ROD0][:3] - S2[ROD0][:3]))


def _support(state: np.ndarray, rod: int) -> str:
    return SUPPORTS[int(supports(state, TASK)[rod])]


def test_the_hand_worked_states_rest_where_the_numbers_below_assume():
    assert [_support(s, 0) for s in (S0, S1, S2, MISSED)] == ["floor", "hand", "box-floor", "floor"]
    assert {_support(s, 1) for s in (S0, S1, S2, MISSED, moved(S1, ROD1_X, 0.08))} == {"floor"}
    assert 0.5 * 0.08 >= C.DMAX[TASK]["pick"] > 0.5 * 0.004  # the pick's tolerance lies between them
    assert MISSED_PAPER < C.DMAX[TASK]["lift-and-drop"] <= MISSED_PAPER + C.CONTACT_PENALTY


def _transition(k: int, skill: str, before, after, predictions: list[ModelPrediction]) -> Transition:
    a, b = (0, 15) if k == 0 else (15, N_FRAMES - 1)
    return Transition(k, skill, np.array([0.5, 0.12, 0.0115, 0.3]), before, after, True, (b - a) * DT, a * DT, b * DT,
                      predictions)


# (deviation as recorded, compute seconds, predicted state) per episode, skill and model
EPISODES = [
    {"pick": {SIM: (0.01, 0.5, moved(S1, ROD1_X, 0.08)), ANA: (0.1, 1e-4, S1)},
     "lift-and-drop": {SIM: (0.04, 0.9, moved(S2, ROD1_X, 0.01)), ANA: (0.3, 3e-4, MISSED)}},
    {"pick": {SIM: (0.02, 0.7, moved(S1, ROD1_X, 0.002)), ANA: (0.3, 2e-4, S1)},
     "lift-and-drop": {SIM: (0.02, 1.1, moved(S2, ROD1_X, 0.01)), ANA: (0.1, 1e-4, S2)}},
    {"pick": {SIM: (0.06, 0.6, moved(S1, ROD1_X, 0.004)), ANA: (0.2, 3e-4, S1)}},  # stopped after the pick
]
GOALS = [True, False, False]
FOUND = [True, True, False]
STATES = {"pick": (S0, S1), "lift-and-drop": (S1, S2)}


def write_hand_episode(path: Path, i: int, metadata: dict | None = None, timing: float = 0.0,
                       deviation_offset: float = 0.0) -> str:
    transitions = [
        _transition(k, skill, *STATES[skill], [ModelPrediction(m, pred, dev + deviation_offset, secs + timing)
                                               for m, (dev, secs, pred) in models.items()])
        for k, (skill, models) in enumerate(EPISODES[i].items())
    ]
    plan = PlanRecord("ours", FOUND[i], [PlanStep(t.skill, t.params, SIM, t.state_after) for t in transitions],
                      {"stop_reason": "goal", "planning_time_s": 1.0 + timing, "expansions": 7})
    md = {"task": TASK, "seed": i, "planner": "ours", "goal_reached": GOALS[i], "wall_time_s": 3.0 + timing}
    return write_episode(path, metadata=md if metadata is None else metadata, frames=make_frames(TASK),
                         transitions=transitions, plan=plan)


@pytest.fixture(scope="module")
def hand_run(tmp_path_factory) -> Path:
    """A bare folder of the three episodes above: no manifest, no run.json."""
    run = tmp_path_factory.mktemp("hand") / "run"
    (run / "episodes").mkdir(parents=True)
    for i in range(len(EPISODES)):
        write_hand_episode(run / episode_file(i), i)
    return run


def test_a_run_is_summarised_by_hand(hand_run):
    r = inspect_path(hand_run)
    assert (r.kind, r.path, r.episodes, r.plan_found, r.goal_reached) == ("run", str(hand_run), 3, 2, 1)
    assert r.goal_rate == pytest.approx(1 / 3)
    assert list(r.transitions_per_skill.items()) == [("lift-and-drop", 2), ("pick", 3)]  # sorted by skill
    assert r.transitions == 5
    assert r.unreadable == [] and r.manifest_problems == []  # a bare folder has nothing to disagree with
    rows = {(d.skill, d.model): d for d in r.deviations}
    assert [(d.skill, d.model) for d in r.deviations] == sorted(rows)
    want = {  # n, mean and max recorded deviation, mean compute, mean contact deviation, wrong-support and wrong rates
        ("lift-and-drop", ANA): (2, 0.2, 0.3, 2e-4, (MISSED_PAPER + C.CONTACT_PENALTY) / 2, 0.5, 0.5),
        ("lift-and-drop", SIM): (2, 0.03, 0.04, 1.0, 0.005, 0.0, 0.0),
        ("pick", ANA): (3, 0.2, 0.3, 2e-4, 0.0, 0.0, 0.0),
        ("pick", SIM): (3, 0.03, 0.06, 0.6, (0.04 + 0.001 + 0.002) / 3, 0.0, 1 / 3),
    }
    assert set(rows) == set(want)
    for key, (n, mean, top, secs, contact, mismatch, wrong) in want.items():
        d = rows[key]
        assert d.n == n, key
        assert (d.mean_deviation, d.max_deviation, d.mean_compute_s) == pytest.approx((mean, top, secs)), key
        assert d.mean_contact_deviation == pytest.approx(contact), key
        assert (d.contact_mismatch_rate, d.wrong_rate) == pytest.approx((mismatch, wrong)), key


def test_the_json_form_adds_the_totals(hand_run):
    d = inspect_path(hand_run).to_dict()
    assert (d["transitions"], d["goal_reached_rate"], d["kind"]) == (5, pytest.approx(1 / 3), "run")
    assert d["transitions_per_skill"] == {"lift-and-drop": 2, "pick": 3}
    assert len(d["deviations"]) == 4 and d["deviations"][0]["skill"] == "lift-and-drop"
    json.dumps(d)  # what --json prints


def test_one_file_is_summarised_alone(hand_run):
    f = hand_run / episode_file(2)
    r = inspect_path(f)
    assert (r.kind, r.episodes, r.plan_found, r.goal_reached, r.transitions_per_skill) == ("file", 1, 0, 0, {"pick": 1})
    assert r.goal_rate == 0.0
    assert [(d.skill, d.model, d.n, d.max_deviation) for d in r.deviations] == [("pick", ANA, 1, 0.2),
                                                                                 ("pick", SIM, 1, 0.06)]


def test_without_a_task_only_the_recorded_deviations_are_summarised(tmp_path):
    f = tmp_path / "episode.mcap"
    write_hand_episode(f, 0, metadata={"seed": 0})  # another tool's file: no task, no goal recorded
    r = inspect_path(f)
    assert (r.episodes, r.plan_found, r.goal_reached) == (1, 1, 0)
    rows = {(d.skill, d.model): d for d in r.deviations}
    assert rows[("lift-and-drop", ANA)].mean_deviation == pytest.approx(0.3)
    assert {(d.mean_contact_deviation, d.contact_mismatch_rate, d.wrong_rate) for d in r.deviations} == {(0.0, 0.0, 0.0)}


def test_an_empty_run_has_no_goal_rate(tmp_path):
    run = tmp_path / "run"
    (run / "episodes").mkdir(parents=True)
    r = inspect_path(run)
    assert (r.episodes, r.transitions, r.goal_rate, r.deviations) == (0, 0, None, [])
    assert r.to_dict()["goal_reached_rate"] is None


def test_a_runs_unreadable_file_is_listed_and_one_unreadable_file_refused(hand_run, tmp_path):
    run = Path(shutil.copytree(hand_run, tmp_path / "run"))
    bad = run / "episodes" / "episode_000007.mcap"
    bad.write_bytes(b"not an mcap file at all")
    r = inspect_path(run)
    assert r.episodes == 3 and len(r.unreadable) == 1
    assert r.unreadable[0].file == "episodes/episode_000007.mcap"
    assert r.unreadable[0].error and not r.unreadable[0].error.startswith(str(bad))  # the table names the file
    with pytest.raises(EpisodeFileError) as e:
        inspect_path(bad)
    assert str(e.value).startswith(f"{bad}: ")


@pytest.mark.parametrize("name, words", [("missing", "does not exist"), ("notes.txt", "neither a run directory"),
                                         ("folder", "not a run directory")])
def test_a_path_that_is_neither_a_run_nor_an_episode_is_refused(tmp_path, name, words):
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "folder").mkdir()
    with pytest.raises(UserError, match=words):
        inspect_path(tmp_path / name)


def test_a_runs_manifest_problems_are_named(tmp_path):
    run = make_run(tmp_path / "run")
    assert inspect_path(run).manifest_problems == []
    shutil.copy(run / "episodes" / "episode_000000.mcap", run / "episodes" / "episode_000005.mcap")
    (run / "episodes" / "episode_000001.mcap").unlink()
    problems = inspect_path(run).manifest_problems
    assert problems == [f"1 episode file(s) not in {MANIFEST}", f"1 file(s) listed in {MANIFEST} but missing"]
    with (run / MANIFEST).open("a") as f:
        f.write("{not json\n")
    problems = inspect_path(run).manifest_problems
    assert len(problems) == 3 and problems[1:] == [f"1 episode file(s) not in {MANIFEST}",
                                                    f"1 file(s) listed in {MANIFEST} but missing"]
    (run / MANIFEST).unlink()  # a run (its run.json says so) whose manifest is gone
    assert inspect_path(run).manifest_problems[-1] == f"3 episode file(s) not in {MANIFEST}"


def _keys(value) -> set[str]:
    if isinstance(value, dict):
        return set(value) | {k for v in value.values() for k in _keys(v)}
    if isinstance(value, list):
        return {k for v in value for k in _keys(v)}
    return set()


def test_fingerprints_ignore_wall_clock_time_and_nothing_else(tmp_path):
    a, b, c = (tmp_path / f"{n}.mcap" for n in "abc")
    write_hand_episode(a, 0)
    write_hand_episode(b, 0, timing=0.25)  # compute, planning and wall times all differ
    write_hand_episode(c, 0, deviation_offset=1e-9)
    assert episode_fingerprint(a) == episode_fingerprint(b) != episode_fingerprint(c)
    content = episode_content(a)
    assert not _keys(content) & TIMING_KEYS
    assert content["n_frames"] == len(content["frames"]) == N_FRAMES
    assert content["plan"]["stats"] == {"stop_reason": "goal", "expansions": 7}
    assert [t["skill"] for t in content["transitions"]] == ["pick", "lift-and-drop"]
    assert isinstance(content["transitions"][0]["state_after"], list)  # arrays as lists: JSON with exact floats
