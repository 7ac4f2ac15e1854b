"""Evaluation: model use per skill and the verdicts on executed steps, on hand-made trials."""

import pytest

from pipeline.evaluate.results import judged_steps, model_use, summarise


def _step(skill, model, wrong):
    return {"skill": skill, "model": model, "terminated": True,
            "models": {m: {"wrong": w, "deviation": 0.0, "contact_mismatches": 0} for m, w in wrong.items()}}


def _trial(seed, plan, executed, goal=True):
    return {"task": "rod-in-box", "method": "ours", "trial": seed, "seed": seed, "plan_found": True,
            "goal_reached": goal, "planning_time_s": 0.1, "model_evals": {}, "plan": plan, "executed": executed}


def test_model_use_and_verdicts():
    sim, app = "simulator", "analytical-pick-place"
    trials = [
        _trial(0, [{"skill": "pick", "model": app}, {"skill": "lift-and-drop", "model": sim}],
               [_step("pick", app, {sim: False, app: False}), _step("lift-and-drop", sim, {sim: False, app: True})]),
        _trial(1, [{"skill": "pick", "model": app}, {"skill": "lift-and-drop", "model": app}],
               [_step("pick", app, {sim: False, app: False}), _step("lift-and-drop", app, {sim: False, app: True})],
               goal=False),
    ]
    use = model_use(trials)
    assert use == {"lift-and-drop": {app: 0.5, sim: 0.5}, "pick": {app: 1.0}}
    j = judged_steps(trials, "rod-in-box")
    # four executed steps; one was planned with a model that was wrong (the analytical drop of trial 1)
    assert j["executed_steps"] == 4 and j["trusted_and_wrong"] == 1
    assert j["trusted_and_wrong_avoidable"] == 1  # the simulator was right on that drop
    assert j["trusted_and_wrong_rate"] == pytest.approx(0.25)
    # one step (the simulator's drop) had a faster model not planned with; it would have been wrong
    assert j["distrusted_faster"] == 1 and j["distrusted_and_right"] == 0
    assert j["per_model"] == {app: {"steps": 3, "wrong": 1}, sim: {"steps": 1, "wrong": 0}}
    r = summarise(trials)["rod-in-box"]["ours"]
    assert r["model_use_per_skill"] == use and r["judged"]["trusted_and_wrong"] == 1
    lo, hi = r["judged"]["trusted_and_wrong_ci95"]  # Wilson 1/4: [0.046, 0.699]
    assert lo == pytest.approx(0.0456, abs=1e-3) and hi == pytest.approx(0.6994, abs=1e-3)


def test_a_wrong_step_is_avoidable_only_when_another_model_was_right():
    sim, app = "simulator", "analytical-pick-place"
    trials = [_trial(0, [], [_step("lift-and-drop", app, {sim: True, app: True}),     # no model right
                             _step("lift-and-drop", sim, {sim: True, app: False}),    # the cheap one was right
                             _step("lift-and-drop", app, {sim: True, app: True}),
                             _step("pick", app, {sim: False, app: False})])]           # not wrong at all
    j = judged_steps(trials, "rod-in-box")
    assert (j["trusted_and_wrong"], j["trusted_and_wrong_avoidable"]) == (3, 1)
    assert judged_steps([_trial(1, [], [])], "rod-in-box")["trusted_and_wrong_avoidable"] == 0
