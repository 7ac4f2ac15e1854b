"""The verdicts an evaluation trial records on its executed steps (pipeline.evaluate.trial.judge_steps):
every model's prediction from the observed state before each step, against the state observed after
it, worked out by hand."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from world_helpers import StandInWorld

from pipeline.evaluate.trial import judge_steps
from planner.planning import ExecutedStep
from planner.records import PlanStep
from planner.state import State
from planner.tasks import Task

SIM, APP = "simulator", "analytical-pick-place"
FLOOR_Z = 0.0115  # a rod lying on the floor: half its height
OPEN = 0.07


def state(ee, rod0, rod1=(0.3, 0.15, FLOOR_Z, -0.2)) -> State:
    return State.from_parts(list(ee), list(rod0), list(rod1), OPEN)


START = state((0.4, 0.0, 0.25, 0.0), (0.5, 0.12, FLOOR_Z, 0.3))
AT_ROD = state((0.5, 0.12, 0.0265, 0.3), (0.5, 0.12, FLOOR_Z, 0.3))  # observed after the pick
DROPPED = state((0.45, 0.05, 0.2, 0.3), (0.45, 0.05, FLOOR_Z, 0.3))  # the rod fell beside the box, on the floor

# what each model predicts, per step: (skill, start it is given, prediction)
PREDICTIONS = {
    ("pick", SIM): AT_ROD,  # exact
    ("pick", APP): state((0.52, 0.12, 0.0265, 0.3), (0.54, 0.12, FLOOR_Z, 0.3)),  # 2 cm hand, 4 cm rod: 0.04 m
    ("lift-and-drop", SIM): state((0.45, 0.05, 0.2, 0.3), (0.43, -0.127, 0.0175, 0.3)),  # on the box floor
    ("lift-and-drop", APP): state((0.45, 0.05, 0.2, 0.3), (0.45, 0.05, 0.06, 0.3)),  # held up: on the box rim
}


class FakeModel:
    def __init__(self, name: str, calls: list, predictions: dict) -> None:
        self.name, self.calls, self.predictions = name, calls, predictions

    def predict_batch(self, skill, states, params):
        self.calls.append((self.name, skill, states.copy(), params.copy()))
        return self.predictions[(skill, self.name)].vec[None]


def pool_of(predictions: dict, calls: list) -> SimpleNamespace:
    return SimpleNamespace(get=lambda name: FakeModel(name, calls, predictions))


def test_each_step_records_every_models_verdict_against_the_observed_state():
    calls: list = []
    pool = pool_of(PREDICTIONS, calls)
    pick, drop = np.array([0.5, 0.12, 0.0265, 0.3]), np.array([0.45, 0.05, 0.2, 0.3])
    steps = [
        ExecutedStep(PlanStep("pick", pick, APP, AT_ROD.vec), START, AT_ROD, SimpleNamespace(terminated=True)),
        ExecutedStep(PlanStep("lift-and-drop", drop, SIM, DROPPED.vec), AT_ROD, DROPPED,
                     SimpleNamespace(terminated=False)),
    ]
    judged = judge_steps(pool, Task("rod-in-box"), SimpleNamespace(steps=steps))

    # every model is asked from the observed state before the step, with the step's parameters
    assert [(m, s) for m, s, _, _ in calls] == [(SIM, "pick"), (APP, "pick"), (SIM, "lift-and-drop"),
                                                (APP, "lift-and-drop")]
    for (_, _, states, params), (before, p) in zip(calls, [(START, pick)] * 2 + [(AT_ROD, drop)] * 2):
        np.testing.assert_array_equal(states, before.vec[None])
        np.testing.assert_array_equal(params, p[None])
    # paper deviation |d ee| + (|d rod0| + |d rod1|) / 2; wrong at pick's 3 cm, lift-and-drop's 8 cm, or
    # with a rod on another support (the box floor or rim against the floor it lies on)
    in_box = 0.5 * math.sqrt(0.02 ** 2 + 0.177 ** 2 + 0.006 ** 2)  # 0.0891
    held_up = 0.5 * (0.06 - FLOOR_Z)  # 0.02425: under 8 cm, but the rod is not on the floor
    assert judged == [
        {"skill": "pick", "model": APP, "terminated": True, "models": {
            SIM: {"wrong": False, "deviation": 0.0, "contact_mismatches": 0},
            APP: {"wrong": True, "deviation": 0.04, "contact_mismatches": 0}}},
        {"skill": "lift-and-drop", "model": SIM, "terminated": False, "models": {
            SIM: {"wrong": True, "deviation": round(in_box, 5), "contact_mismatches": 1},
            APP: {"wrong": True, "deviation": round(held_up, 5), "contact_mismatches": 1}}},
    ]


def test_a_prediction_just_inside_the_tolerance_is_right():
    near = state((0.5, 0.12, 0.0265, 0.3), (0.5 + 0.0599, 0.12, FLOOR_Z, 0.3))  # 2.995 cm: under 3 cm
    pool = pool_of({**PREDICTIONS, ("pick", APP): near}, [])
    step = ExecutedStep(PlanStep("pick", np.zeros(4), APP, AT_ROD.vec), START, AT_ROD,
                        SimpleNamespace(terminated=True))
    (judged,) = judge_steps(pool, Task("rod-in-box"), SimpleNamespace(steps=[step]))
    assert judged["models"][APP] == {"wrong": False, "deviation": 0.02995, "contact_mismatches": 0}


def fake_trial_parts(monkeypatch, calls: list) -> None:
    """run_trial's world, planner, MDEs and clock replaced: the planner expands two states and finds
    no plan, the clock reads 10.0 s at the start and 12.5 s at the end."""
    from pipeline.evaluate import trial

    def plan(world, task, start, method, pool, pre, settings, seed, on_expand):
        assert world.record is False  # a trial keeps no frames
        calls.append(("plan", task.name, method, pre, seed, world.resets))
        on_expand("simulator", np.array([0.1234567, 2.0]))
        on_expand("analytical-pick-place", np.array([-0.0000049, 1e-6]))
        outcome = SimpleNamespace(execution=None, to_dict=lambda: {"plan_found": False, "goal_reached": False})
        return outcome

    monkeypatch.setattr(trial, "PybulletWorld", StandInWorld)
    monkeypatch.setattr(trial, "plan_and_execute", plan)
    monkeypatch.setattr(trial, "load_mdes", lambda d, task: calls.append(("mdes", d, task)) or "MDESET")
    monkeypatch.setattr(trial, "time", SimpleNamespace(perf_counter=iter([10.0, 12.5]).__next__))


def test_a_trial_line_holds_its_identity_the_plan_and_the_search_tree(monkeypatch):
    from pipeline.evaluate.trial import TrialSpec, _run_trial
    from planner.planning import PlannerSettings

    calls: list = []
    fake_trial_parts(monkeypatch, calls)
    spec = TrialSpec("rod-in-box", "ours", trial=7, seed=99, planner=PlannerSettings(), mdes_dir="MDES")
    line = _run_trial(spec, pool=None)
    assert calls == [("mdes", "MDES", "rod-in-box"), ("plan", "rod-in-box", "ours", "MDESET", 99,
                                                      [("rod-in-box", 99)])]
    assert line == {"task": "rod-in-box", "method": "ours", "trial": 7, "seed": 99, "plan_found": False,
                    "goal_reached": False, "executed": [], "wall_time_s": 2.5,
                    "tree": [{"queue": "simulator", "state": [0.12346, 2.0]},
                             {"queue": "analytical-pick-place", "state": [-0.0, 0.0]}]}


def test_a_baseline_loads_no_mdes_and_a_trial_may_keep_no_tree(monkeypatch):
    from dataclasses import replace

    from pipeline.evaluate.trial import TrialSpec, _run_trial
    from planner.planning import PlannerSettings

    calls: list = []
    fake_trial_parts(monkeypatch, calls)
    spec = TrialSpec("rod-in-box", "simulator-only", trial=0, seed=5, planner=PlannerSettings(), mdes_dir="MDES",
                     record_tree=False)
    line = _run_trial(spec, pool=None)
    assert calls == [("plan", "rod-in-box", "simulator-only", None, 5, [("rod-in-box", 5)])]
    assert line["tree"] == [] and line["wall_time_s"] == 2.5
    calls.clear()
    fake_trial_parts(monkeypatch, calls)
    _run_trial(replace(spec, method="one-queue", record_tree=True), pool=None)  # one queue, learned preconditions
    assert calls[0] == ("mdes", "MDES", "rod-in-box")


def test_a_baseline_trial_runs_in_the_world_without_mdes():
    """analytical-only plans without learned preconditions: its trial needs no MDE directory."""
    from pipeline.evaluate.trial import TrialSpec, run_trial
    from planner.domain import PlannerSettings

    line = run_trial(TrialSpec("rod-in-box", "analytical-only", 0, 7, PlannerSettings(timeout_s=30.0), None))
    assert line["method"] == "analytical-only" and line["plan_found"]
    assert line["executed"] and all(s["model"] == APP for s in line["executed"])
    assert {m for s in line["executed"] for m in s["models"]} == {SIM, APP}  # every model judged all the same
