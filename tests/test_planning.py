"""Planning glue: the models and preconditions each method plans with, executing a plan (abort on a
failed skill precondition, success on the true state), and the task domain's duplicate key and cost."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from conftest import make_state

from planner import planning
from planner.constants import EPSILON, QUEUE_WEIGHTS
from planner.domain import KEY_POS, PlannerSettings, TaskDomain
from planner.records import PlanStep
from planner.state import State
from planner.tasks import Task
from planner.world.world import StepInfo

# --- which models and preconditions each method gets ---------------------------------------------


@dataclass
class StubModel:
    name: str
    calls: list = field(default_factory=list)

    def predict_batch(self, skill, states, params):
        self.calls.append((skill, len(states)))
        return states + 1.0


class StubPool:
    """ModelPool without building models (the simulator would start pybullet)."""

    def __init__(self, task: Task) -> None:
        self.task = task
        self.made: dict[str, StubModel] = {}

    def get(self, name: str) -> StubModel:
        return self.made.setdefault(name, StubModel(name))


class RecordingPreconditions:
    def __init__(self) -> None:
        self.calls: list[tuple[str, str, int]] = []

    def precondition(self, skill, model, states, params):
        self.calls.append((skill, model, len(states)))
        return np.arange(len(states)) % 2 == 0


@pytest.mark.parametrize(("task", "method", "names", "uses_pre"), [
    ("rod-in-box", "ours", ["simulator", "analytical-pick-place"], True),
    ("rod-in-box", "one-queue", ["simulator", "analytical-pick-place"], True),
    ("rod-in-box", "random-model", ["simulator", "analytical-pick-place"], False),
    ("rod-in-box", "simulator-only", ["simulator"], False),
    ("rod-in-box", "analytical-only", ["analytical-pick-place"], False),
    ("rod-in-drawer", "ours", ["simulator", "analytical-drawer", "analytical-pick-place"], True),
    ("rod-in-drawer", "random-model", ["simulator", "analytical-drawer", "analytical-pick-place"], False),
    ("rod-in-drawer", "simulator-only", ["simulator"], False),
    ("rod-in-drawer", "analytical-only", ["analytical-pick-place"], False),
])
def test_search_models_per_method(task, method, names, uses_pre):
    pool, pre = StubPool(Task(task)), RecordingPreconditions()
    models, weights = planning.search_models(method, pool, pre)
    assert [m.name for m in models] == names  # slowest (the simulator) first
    assert weights == (QUEUE_WEIGHTS[task] if len(names) > 1 else QUEUE_WEIGHTS[task][:1])
    states, params = np.zeros((3, 16)), np.zeros((3, 4))
    for m in models:
        ok = m.precondition("pick", states, params)
        assert ok.dtype == bool and ok.shape == (3,)
        assert ok.tolist() == ([True, False, True] if uses_pre else [True] * 3)
        assert np.array_equal(m.predict("pick", states, params), states + 1.0)
        assert m.model is pool.made[m.name]  # the pool's shared instance
    assert pre.calls == ([("pick", n, 3) for n in names] if uses_pre else [])


def test_plan_from_passes_the_task_epsilon_weights_and_limits(monkeypatch):
    seen = {}

    def fake_plan(domain, models, start, method, **kw):
        seen.update(domain=domain, models=[m.name for m in models], start=start, method=method, **kw)
        return "result"

    monkeypatch.setattr(planning, "plan", fake_plan)
    task = Task("rod-in-drawer")
    settings = PlannerSettings(timeout_s=7.0, max_expansions=11, params_per_skill=2)
    start = make_state()
    assert planning.plan_from(task, start, "one-queue", StubPool(task), None, settings, seed=3) == "result"
    assert seen["epsilon"] == EPSILON["rod-in-drawer"] == 10.0
    assert seen["weights"] == QUEUE_WEIGHTS["rod-in-drawer"]
    assert (seen["timeout_s"], seen["max_expansions"], seen["seed"]) == (7.0, 11, 3)
    assert seen["method"] == "one-queue" and seen["start"] is start.vec
    assert isinstance(seen["domain"], TaskDomain) and seen["domain"].params_per_skill == 2
    from planner.errors import UserError

    with pytest.raises(UserError, match="unknown method"):
        planning.plan_from(task, start, "fastest", StubPool(task), None, settings, seed=0)


# --- executing a plan -----------------------------------------------------------------------------


def state_at(x: float) -> State:
    """A distinguishable state: the hand at x."""
    return make_state(ee=(x, 0.0, 0.25, 0.0))


class ScriptedWorld:
    """Executes skills by moving the observed hand +0.1 per step; the true hand is `offset` further,
    and the world calls it a success when the true hand is beyond x = 1."""

    def __init__(self, x0: float, offset: float = 1.0) -> None:
        self.x, self.offset = x0, offset
        self.executed: list[str] = []

    def execute(self, skill, params):
        self.executed.append(skill)
        self.x += 0.1
        return state_at(self.x), StepInfo(True, 1.0, 0.0, state_at(self.x + self.offset))

    def goal_reached(self) -> bool:
        return bool(self.x + self.offset > 1.0)


class GoalOnTrueHand:
    """A task stand-in: the goal is a hand beyond x = 1 (only the true state gets there)."""

    name = "rod-in-box"

    def is_goal(self, s: State) -> bool:
        return bool(s.vec[0] > 1.0)


def steps(n: int) -> list[PlanStep]:
    return [PlanStep(f"skill{i}", np.array([float(i)]), "simulator", state_at(0.0).vec) for i in range(n)]


def test_execute_plan_stops_at_the_first_failed_skill_precondition(monkeypatch):
    seen = []

    def pre(task, skill, obs, params):
        seen.append((skill, round(float(obs.vec[0]), 6)))
        return skill != "skill2"

    monkeypatch.setattr(planning, "skill_precondition", pre)
    world = ScriptedWorld(0.0)
    out = planning.execute_plan(world, GoalOnTrueHand(), state_at(0.0), steps(4))
    assert world.executed == ["skill0", "skill1"] and out.aborted_at == 2
    # each precondition is checked on the observed state the previous step left
    assert seen == [("skill0", 0.0), ("skill1", 0.1), ("skill2", 0.2)]
    assert [e.step.skill for e in out.steps] == ["skill0", "skill1"]
    assert [round(float(e.before.vec[0]), 6) for e in out.steps] == [0.0, 0.1]
    assert [round(float(e.after.vec[0]), 6) for e in out.steps] == [0.1, 0.2]
    # the world judges the goal on its truth after the last executed step (hand at 1.2): reached
    assert out.goal_reached is True


def test_execute_plan_asks_the_world_for_success(monkeypatch):
    monkeypatch.setattr(planning, "skill_precondition", lambda *a: True)

    class GoalOnObservedOnly(GoalOnTrueHand):
        def is_goal(self, s):  # goal: hand in [0.25, 0.35), where the observation ends and the truth does not
            return bool(0.25 <= s.vec[0] < 0.35)

    # the observed hand ends at 0.3, which the task's state test calls a goal; the truth is 0.3 too
    world = ScriptedWorld(0.0, offset=0.0)
    out = planning.execute_plan(world, GoalOnObservedOnly(), state_at(0.0), steps(3))
    assert out.aborted_at is None and world.executed == ["skill0", "skill1", "skill2"]
    assert out.goal_reached is False  # the world's verdict, not the state test on the observation
    # the truth 1 m further: the world says reached though the observation is nowhere near x = 1
    out = planning.execute_plan(ScriptedWorld(0.0), GoalOnTrueHand(), state_at(0.0), steps(3))
    assert out.goal_reached is True
    # an empty plan: the world judges its start
    out = planning.execute_plan(ScriptedWorld(0.5), GoalOnTrueHand(), state_at(0.0), [])
    assert out.goal_reached is True and out.steps == [] and out.aborted_at is None
    out = planning.execute_plan(ScriptedWorld(0.5, offset=0.0), GoalOnTrueHand(), state_at(1.5), [])
    assert out.goal_reached is False
    # aborted at the first step: nothing runs, the world judges the untouched start
    monkeypatch.setattr(planning, "skill_precondition", lambda *a: False)
    world = ScriptedWorld(-0.5)
    out = planning.execute_plan(world, GoalOnTrueHand(), state_at(0.0), steps(2))
    assert (out.aborted_at, world.executed, out.goal_reached) == (0, [], False)


# --- the domain's duplicate key and cost ----------------------------------------------------------


def test_state_key_folds_yaw_by_pi_and_rounds_to_its_resolution():
    dom = TaskDomain(Task("rod-in-box"))
    s = make_state(ee=(0.4, 0.0, 0.25, 0.3), rod0=(0.5, 0.12, 0.0115, 1.2), rod1=(0.3, 0.15, 0.0115, -0.4)).vec
    key = dom.state_key(s)
    assert isinstance(hash(key), int)
    for i in (3, 7, 11):  # hand, rod0, rod1 yaw: turned by +-pi (or 2 pi) they look the same
        for turn in (math.pi, -math.pi, 2 * math.pi, 3 * math.pi):
            t = s.copy()
            t[i] += turn
            assert dom.state_key(t) == key, (i, turn)
        t = s.copy()
        t[i] += math.pi / 2  # a quarter turn is another state
        assert dom.state_key(t) != key, i
        t = s.copy()
        t[i] += 0.2  # two yaw bins (0.1 rad) away
        assert dom.state_key(t) != key, i
    # positions: 1 cm resolution, the z and the drawer count too; the width at 5 mm
    for i, delta in [(0, 0.02), (1, -0.02), (2, 0.02), (4, 0.02), (6, 0.02), (9, 0.02), (10, 0.02),
                     (13, 0.02), (14, 0.02), (15, 0.02), (12, 0.01)]:
        t = s.copy()
        t[i] += delta
        assert dom.state_key(t) != key, i
    t = s.copy()
    t[[0, 1, 2, 4, 5, 6, 8, 9, 10, 13, 14, 15]] += 0.2 * KEY_POS  # within the rounding of every position
    t[12] += 0.001
    assert dom.state_key(t) == key


def test_cost_is_horizontal_plus_vertical_hand_travel():
    dom = TaskDomain(Task("rod-in-box"))
    a = make_state(ee=(0.1, 0.2, 0.3, 0.0)).vec
    b = make_state(ee=(0.4, 0.6, 0.1, 2.0), rod0=(0.0, 0.0, 0.5, 1.0)).vec  # yaw and rods do not count
    # horizontal sqrt(0.3^2 + 0.4^2) = 0.5, vertical |0.1 - 0.3| = 0.2
    assert dom.cost(a, None, b) == pytest.approx(0.7, abs=1e-12)
    assert dom.cost(b, None, a) == pytest.approx(0.7, abs=1e-12)
    assert dom.cost(a, None, a) == 0.0


# --- the model pool and a plan's outcome ------------------------------------------------------------


def test_a_pool_builds_each_model_once_and_hands_the_simulator_to_its_workers_only_when_asked(monkeypatch):
    made, pools = [], []
    monkeypatch.setattr(planning, "make_model", lambda name, task: made.append(name) or StubModel(name))
    import planner.models.sim_pools as sim_pools

    monkeypatch.setattr(sim_pools, "simulator_pool",
                        lambda task, workers, backend: pools.append((task.name, workers, backend)) or "shared")
    task = Task("rod-in-box")
    pool = planning.ModelPool(task)
    a = pool.get("analytical-pick-place")
    assert pool.get("analytical-pick-place") is a and pool.get("simulator").name == "simulator"
    assert made == ["analytical-pick-place", "simulator"] and pools == []
    assert planning.ModelPool(task, sim_workers=2, sim_backend="ray").get("simulator") == "shared"
    assert pools == [("rod-in-box", 2, "ray")] and made == ["analytical-pick-place", "simulator"]
    closed = []
    a.close = lambda: closed.append("a")
    with pool:
        pass
    assert closed == ["a"]
    pool.get("analytical-pick-place")  # a closed pool builds afresh
    assert made == ["analytical-pick-place", "simulator", "analytical-pick-place"]


def _result(found: bool) -> planning.SearchResult:
    from planner.search import SearchStats

    return planning.SearchResult("ours", found, "goal" if found else "exhausted", [], 1.0 if found else None,
                                 SearchStats(expansions={}, model_evals={}))


def test_an_outcome_reaches_the_goal_only_when_its_execution_did():
    missed = planning.PlanOutcome(_result(True), planning.PlanExecution(steps=[], goal_reached=False))
    reached = planning.PlanOutcome(_result(True), planning.PlanExecution(steps=[], goal_reached=True))
    none = planning.PlanOutcome(_result(False), None)
    assert (missed.goal_reached, reached.goal_reached, none.goal_reached) == (False, True, False)
    assert planning.PlanExecution().goal_reached is False
    assert none.to_dict()["aborted_at"] is None and none.to_dict()["goal_reached"] is False
    aborted = planning.PlanOutcome(_result(True), planning.PlanExecution(aborted_at=1))
    assert aborted.to_dict()["aborted_at"] == 1
