"""Tests of the multi-model search on a tiny integer grid, with expected values worked out by hand.

States are integer cells (1-D [x] or 2-D [x, y]); the skill "step" moves by params (one cell),
"jump" by two cells at a higher cost. Models are exact, restricted or wrong by construction.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.constants import METHODS
from planner.methods import MethodSpec, method_spec
from planner.search import Action, plan, task_search_params

Pre = Callable[[np.ndarray, np.ndarray], bool]  # (state, params) of one action -> trusted?


@dataclass
class Grid:
    """Cells inside [0, size) per axis minus `blocked`; 4-connected steps (and optional jumps)."""

    size: tuple[int, ...]
    goal: tuple[int, ...]
    blocked: frozenset[tuple[int, ...]] = frozenset()
    jump_cost: float | None = None  # if set, a "jump" skill moves two cells along +x at this cost
    action_calls: list[tuple[int, ...]] = field(default_factory=list)

    def free(self, cell: tuple[int, ...]) -> bool:
        return all(0 <= c < n for c, n in zip(cell, self.size)) and cell not in self.blocked

    def moves(self) -> list[tuple[int, ...]]:
        d = len(self.size)
        return [tuple(s * (i == j) for j in range(d)) for i in range(d) for s in (1, -1)]

    def is_goal(self, state: np.ndarray) -> bool:
        return self.state_key(state) == self.goal

    def heuristic(self, state: np.ndarray) -> float:
        return float(np.abs(state - np.array(self.goal)).sum())

    def actions(self, state: np.ndarray, rng: np.random.Generator) -> list[Action]:
        cell = self.state_key(state)
        self.action_calls.append(cell)
        out = [Action("step", np.array(m)) for m in self.moves() if self.free(_add(cell, m))]
        if self.jump_cost is not None:
            jump = (2,) + (0,) * (len(cell) - 1)
            if self.free(_add(cell, jump)):
                out.append(Action("jump", np.array(jump)))
        return out

    def state_key(self, state: np.ndarray) -> tuple[int, ...]:
        return tuple(int(round(v)) for v in state)

    def cost(self, state: np.ndarray, action: Action, next_state: np.ndarray) -> float:
        return self.jump_cost if action.skill == "jump" else 1.0


def _add(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(x + y for x, y in zip(a, b))


@dataclass
class FakeModel:
    """s' = s + params, or `wrong(s, params)` where that returns a state; logs every call."""

    name: str
    pre: Pre = lambda s, p: True
    wrong: Callable[[np.ndarray, np.ndarray], np.ndarray | None] = lambda s, p: None
    clock: list[float] | None = None  # if given, each predicted action advances clock[0] by 1 s
    predict_calls: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)
    pre_calls: list[tuple[str, int]] = field(default_factory=list)  # (skill, batch size)

    def predict(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        self.predict_calls.append((skill, states.copy(), params.copy()))
        if self.clock is not None:
            self.clock[0] += len(states)
        out = []
        for s, p in zip(states, params):
            w = self.wrong(s, p)
            out.append(s + p if w is None else w)
        return np.array(out)

    def precondition(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        self.pre_calls.append((skill, len(states)))
        return np.array([self.pre(s, p) for s, p in zip(states, params)], dtype=bool)


def _run(grid: Grid, models: list[FakeModel], start: tuple[int, ...], method: str = "ours", **kw):
    trace: list[tuple[str, tuple[int, ...]]] = []
    kw.setdefault("weights", {1: (10.0,), 2: (10.0, 1.0), 3: (10.0, 1.1, 1.0)}[len(models)])
    kw.setdefault("epsilon", 1.0)

    def on_expand(queue: str, state: np.ndarray) -> None:
        trace.append((queue, grid.state_key(state)))

    result = plan(grid, models, np.array(start, dtype=float), method, on_expand=on_expand, **kw)
    return result, trace


def _replay_under_exact_model(grid: Grid, start: tuple[int, ...], steps) -> bool:
    """True if every step is allowed by the domain and lands where an exact model says."""
    cell = start
    for step in steps:
        nxt = _add(cell, tuple(int(v) for v in step.params))
        if not grid.free(nxt) or grid.state_key(step.predicted) != nxt:
            return False
        cell = nxt
    return grid.is_goal(np.array(cell))


# --- multi-queue ("ours") ------------------------------------------------------------------------


def test_ours_expansion_order_deferral_and_plan():
    # Line 0..4, goal 4, w = (10, 1), eps = 1. The fast model cannot predict the step 1 -> 2.
    # Keys: anchor 10h + g, fast h + g. The fast queue pops 0 (key 4) and 1 (key 4); at 1 it predicts
    # the step back to 0 and defers +1. The fast queue is then empty, so the anchor pops 1 (key 31)
    # and expands exactly the deferred +1 with the simulator. The fast queue then pops 2 and 3, and
    # pops 4, the goal.
    grid = Grid(size=(5,), goal=(4,))
    sim = FakeModel("sim")
    fast = FakeModel("fast", pre=lambda s, p: not (s[0] == 1 and p[0] == 1))
    result, trace = _run(grid, [sim, fast], (0,), weights=(10.0, 1.0))

    assert trace == [("fast", (0,)), ("fast", (1,)), ("anchor", (1,)), ("fast", (2,)), ("fast", (3,))]
    assert result.plan_found and result.stop_reason == "goal"
    assert [s.model for s in result.steps] == ["fast", "sim", "fast", "fast"]
    assert [grid.state_key(s.predicted) for s in result.steps] == [(1,), (2,), (3,), (4,)]
    assert result.cost == 4.0
    # The anchor expanded only the deferred action, and the actions were generated once per node.
    assert [(c[1].tolist(), c[2].tolist()) for c in sim.predict_calls] == [([[1.0]], [[1.0]])]
    assert grid.action_calls == [(0,), (1,), (2,), (3,)]
    st_ = result.stats
    assert st_.expansions == {"anchor": 1, "fast": 4}
    assert st_.model_evals == {"step": {"sim": 1, "fast": 6}}
    assert (st_.deferred, st_.fallbacks) == (1, 1)  # the deferred step went to the simulator
    assert (st_.nodes_generated, st_.duplicates, st_.reconnections) == (5, 3, 0)
    # One batched precondition call per (expansion, skill, model): batch sizes are the action counts.
    assert fast.pre_calls == [("step", 1), ("step", 2), ("step", 1), ("step", 2), ("step", 2)]
    assert sim.pre_calls == []  # the slowest model is the last resort: never asked
    assert (st_.precondition_calls, st_.precondition_evals) == (5, 8)  # the five of the fast model


def test_ours_three_queues_deferred_actions_go_to_the_next_cheap_queue():
    # Line 0..3, goal 3, w = (10, 1.1, 1), eps = 1. The fast model has no precondition at x = 1, so the
    # fast queue defers both actions there; the mid queue (key 1.1 * 3 = 3.3 < anchor 21) pops 1 and
    # predicts both deferred actions with "mid", which empties A_inc and closes 1 everywhere.
    grid = Grid(size=(4,), goal=(3,))
    sim, mid = FakeModel("sim"), FakeModel("mid")
    fast = FakeModel("fast", pre=lambda s, p: s[0] != 1)
    result, trace = _run(grid, [sim, mid, fast], (0,), weights=(10.0, 1.1, 1.0))

    assert trace == [("fast", (0,)), ("fast", (1,)), ("mid", (1,)), ("fast", (2,))]
    assert [s.model for s in result.steps] == ["fast", "mid", "fast"]
    assert result.stats.expansions == {"anchor": 0, "mid": 1, "fast": 3}
    assert result.stats.model_evals == {"step": {"sim": 0, "mid": 2, "fast": 3}}
    assert result.stats.deferred == 2
    assert [p.tolist() for _, _, p in mid.predict_calls] == [[[1.0], [-1.0]]]
    assert sim.predict_calls == [] and sim.pre_calls == []


@pytest.mark.parametrize(("weights", "first_queue"), [((1.0, 1.0), "fast"), ((0.5, 1.0), "anchor")])
def test_anchor_is_selected_only_when_strictly_smaller(weights, first_queue):
    # Start 0, goal 4, eps 1: with w = (1, 1) both keys are 4 (a tie goes to the cheap queue);
    # with w0 = 0.5 the anchor key is 2 < 4.
    grid = Grid(size=(5,), goal=(4,))
    _, trace = _run(grid, [FakeModel("sim"), FakeModel("fast")], (0,), weights=weights, max_expansions=1)
    assert trace == [(first_queue, (0,))]


def test_queue_keys_are_the_original_implementations():
    # w = (3, 2), eps = 1, fast trusted everywhere, line 0..4. Anchor 3h + g, fast 2(h + g) = 8 on the
    # straight path. At x = 3 (g 3, h 1) the anchor key is 6 < 8, so the anchor expands 3 and pops the
    # goal. With the pseudocode's anchor key 3(h + g) = 12 the fast queue would do everything.
    grid = Grid(size=(5,), goal=(4,))
    result, trace = _run(grid, [FakeModel("sim"), FakeModel("fast")], (0,), weights=(3.0, 2.0))
    assert trace == [("fast", (0,)), ("fast", (1,)), ("fast", (2,)), ("anchor", (3,))]
    assert [s.model for s in result.steps] == ["fast"] * 4


# --- full expansion ----------------------------------------------------------------------------------


def test_full_expansion_gives_each_action_the_fastest_valid_model():
    # From x = 2 on a line 0..5 with step and jump: actions step +1 -> 3, step -1 -> 1, jump +2 -> 4.
    # fast: only targets 2..3; mid and sim: targets != 1. So step +1 -> fast, jump -> mid,
    # step -1 -> sim, the model of last resort, which is not asked. Each model's precondition only
    # sees what faster ones refused.
    grid = Grid(size=(6,), goal=(5,), jump_cost=5.0)
    sim = FakeModel("sim", pre=lambda s, p: s[0] + p[0] != 1)
    mid = FakeModel("mid", pre=lambda s, p: s[0] + p[0] != 1)
    fast = FakeModel("fast", pre=lambda s, p: 2 <= s[0] + p[0] <= 3)
    result, trace = _run(grid, [sim, mid, fast], (2,), "one-queue", max_expansions=1)

    assert trace == [("anchor", (2,))] and result.stop_reason == "max-expansions"
    assert result.stats.model_evals == {
        "step": {"sim": 1, "mid": 0, "fast": 1},
        "jump": {"sim": 0, "mid": 1, "fast": 0},
    }
    assert [p.tolist() for _, _, p in fast.predict_calls] == [[[1.0]]]
    assert [p.tolist() for _, _, p in mid.predict_calls] == [[[2.0]]]
    assert [p.tolist() for _, _, p in sim.predict_calls] == [[[-1.0]]]
    assert result.stats.fallbacks == 1
    assert fast.pre_calls == [("step", 2), ("jump", 1)]
    assert mid.pre_calls == [("step", 1), ("jump", 1)]
    assert sim.pre_calls == []
    assert result.stats.expansions == {"anchor": 1}


# --- duplicates ----------------------------------------------------------------------------------------


def test_duplicates_reconnect_to_the_cheaper_parent():
    # One queue, w0 = 1, eps = 1, line 0..4, goal 3; step costs 1, jump (+2) costs 5. f = h + g.
    # Expand 0: 1 (f 3), 2 by jump (g 5, f 6). Expand 1: 2 again with g 2 -> reconnect, f 3; 3 by jump
    # (g 6). Expand 2: 3 again with g 3 -> reconnect. Pop 3: goal, via three steps.
    grid = Grid(size=(5,), goal=(3,), jump_cost=5.0)
    result, trace = _run(grid, [FakeModel("sim")], (0,), "one-queue", weights=(1.0,))

    assert trace == [("anchor", (0,)), ("anchor", (1,)), ("anchor", (2,))]
    assert [s.skill for s in result.steps] == ["step", "step", "step"] and result.cost == 3.0
    # Duplicates: 2 and 0 from 1; 3 and 1 from 2.
    assert (result.stats.duplicates, result.stats.reconnections, result.stats.nodes_generated) == (4, 2, 5)


def test_a_duplicate_keeps_its_deferred_actions():
    # 2x2 grid, unreachable goal (all keys tie at 10, FIFO). The fast queue pops (0,0), then (1,0),
    # where it defers both actions, then (0,1) and (1,1), which reaches (1,0) again as a duplicate.
    # The anchor must still expand exactly the two deferred actions of (1,0), not regenerate them.
    grid = Grid(size=(2, 2), goal=(5, 5))
    sim = FakeModel("sim")
    fast = FakeModel("fast", pre=lambda s, p: tuple(s) != (1, 0))
    result, trace = _run(grid, [sim, fast], (0, 0))
    assert trace == [("fast", (0, 0)), ("fast", (1, 0)), ("fast", (0, 1)), ("fast", (1, 1)), ("anchor", (1, 0))]
    assert grid.action_calls == [(0, 0), (1, 0), (0, 1), (1, 1)]
    assert [p.tolist() for _, _, p in sim.predict_calls] == [[[-1.0, 0.0], [0.0, 1.0]]]
    assert result.stop_reason == "exhausted" and result.stats.deferred == 2


def test_no_node_is_expanded_twice_in_a_queue():
    # Open 4x4 grid, goal unreachable behind a wall, so the whole grid is searched.
    wall = frozenset((2, y) for y in range(4))
    grid = Grid(size=(4, 4), goal=(3, 3), blocked=wall)
    fast = FakeModel("fast", pre=lambda s, p: s[1] < 2)
    result, trace = _run(grid, [FakeModel("sim"), fast], (0, 0))
    assert result.stop_reason == "exhausted" and not result.plan_found and result.steps == []
    for q in ("anchor", "fast"):
        cells = [c for name, c in trace if name == q]
        assert len(cells) == len(set(cells))
    assert {c for _, c in trace} == {(x, y) for x in range(2) for y in range(4)}
    assert result.stats.nodes_generated == 8 and result.stats.duplicates > 0


# --- methods -------------------------------------------------------------------------------------------


def _three_models(clock: list[float] | None = None) -> list[FakeModel]:
    # fast is wrong for x >= 2 (predicts no motion), and its precondition knows it.
    return [
        FakeModel("sim", clock=clock),
        FakeModel("mid", pre=lambda s, p: s[0] < 3),
        FakeModel("fast", pre=lambda s, p: s[0] < 2, wrong=lambda s, p: s.copy() if s[0] >= 2 else None),
    ]


def test_simulator_only_uses_model_zero_without_preconditions():
    models = _three_models()
    result, _ = _run(Grid(size=(5,), goal=(4,)), models, (0,), "simulator-only")
    assert result.plan_found and {s.model for s in result.steps} == {"sim"}
    assert result.stats.model_evals["step"]["sim"] > 0
    assert result.stats.model_evals["step"]["mid"] == result.stats.model_evals["step"]["fast"] == 0
    assert result.stats.precondition_calls == 0 and all(m.pre_calls == [] for m in models)
    assert set(result.stats.expansions) == {"anchor"}


def test_analytical_only_uses_the_fastest_model_even_where_it_is_wrong():
    # fast predicts "no motion" from x >= 2, so the search never gets past 2: exhausted.
    grid = Grid(size=(5,), goal=(4,))
    models = _three_models()
    result, trace = _run(grid, models, (0,), "analytical-only")
    assert result.stop_reason == "exhausted"
    assert trace == [("anchor", (0,)), ("anchor", (1,)), ("anchor", (2,))]
    assert result.stats.model_evals == {"step": {"sim": 0, "mid": 0, "fast": 5}}
    assert result.stats.precondition_calls == 0


def test_one_queue_uses_preconditions_and_finds_a_valid_plan():
    grid = Grid(size=(5,), goal=(4,))
    result, trace = _run(grid, _three_models(), (0,), "one-queue")
    assert set(q for q, _ in trace) == {"anchor"}
    # 0 -> 1 and 1 -> 2 by fast (x < 2), 2 -> 3 by mid (x < 3), 3 -> 4 by sim.
    assert [s.model for s in result.steps] == ["fast", "fast", "mid", "sim"]
    assert _replay_under_exact_model(grid, (0,), result.steps)


def test_random_model_is_a_seeded_mixture():
    grid = Grid(size=(8, 8), goal=(7, 7))

    def run(seed: int) -> dict:
        result, _ = _run(grid, _three_models(), (0, 0), "random-model", seed=seed)
        d = result.to_dict()
        for k in ("time_in_model_s", "time_in_precondition_s", "planning_time_s"):
            d["stats"].pop(k)
        return d

    a, b = run(7), run(7)
    assert a == b
    evals = a["stats"]["model_evals"]["step"]
    assert all(evals[m] > 0 for m in ("sim", "mid", "fast"))
    assert a["stats"]["precondition_calls"] == 0
    assert any(run(s)["stats"]["model_evals"] != a["stats"]["model_evals"] for s in (8, 9, 10))


def test_method_specs_cover_every_method_and_reject_unknown_names():
    assert all(isinstance(method_spec(m), MethodSpec) for m in METHODS)
    with pytest.raises(ValueError):
        method_spec("ours-but-faster")
    # the paper's methods: only ours and one-queue ask learned preconditions (so only they load MDEs),
    # only ours has a queue per model; the baselines take all models, the simulator's or the fastest's
    assert [m for m in METHODS if method_spec(m).use_preconditions] == ["ours", "one-queue"]
    assert [m for m in METHODS if method_spec(m).multi_queue] == ["ours"]
    models = ["sim", "mid", "fast"]
    assert {m: method_spec(m).select(models) for m in METHODS} == {
        "ours": models, "one-queue": models, "simulator-only": ["sim"], "analytical-only": ["fast"],
        "random-model": models}
    assert [m for m in METHODS if method_spec(m).choice == "random"] == ["random-model"]
    assert task_search_params("rod-in-drawer") == {"weights": (10.0, 1.1, 1.0), "epsilon": 10.0}


def test_bad_inputs_are_refused():
    grid = Grid(size=(3,), goal=(2,))
    with pytest.raises(ValueError):
        plan(grid, [FakeModel("sim"), FakeModel("fast")], np.array([0.0]), "ours", weights=(1.0,), epsilon=1.0)
    with pytest.raises(TypeError):
        plan(grid, [FakeModel("sim")], [0.0], "ours", weights=(1.0,), epsilon=1.0)


# --- stops -------------------------------------------------------------------------------------------


def test_timeout_with_an_injected_clock():
    # The simulator takes 1 s per predicted action. Expanding 0 costs 1 s, expanding 1 costs 2 s;
    # at the next pop 3 s >= 2.5 s have passed.
    clock = [0.0]
    models = _three_models(clock)
    grid = Grid(size=(20,), goal=(19,))
    result, trace = _run(grid, models, (0,), "simulator-only", timeout_s=2.5, clock=lambda: clock[0])
    assert result.stop_reason == "timeout" and not result.plan_found
    assert trace == [("anchor", (0,)), ("anchor", (1,))]
    assert result.stats.time_in_model_s == {"sim": 3.0, "mid": 0.0, "fast": 0.0}
    assert result.stats.planning_time_s == 3.0


def test_max_expansions():
    result, trace = _run(Grid(size=(20,), goal=(19,)), _three_models(), (0,), "ours", max_expansions=3)
    assert result.stop_reason == "max-expansions" and len(trace) == 3
    assert sum(result.stats.expansions.values()) == 3


def test_goal_at_start_and_json():
    result, trace = _run(Grid(size=(3,), goal=(1,)), _three_models(), (1,))
    assert result.plan_found and result.steps == [] and result.cost == 0.0 and trace == []
    result, _ = _run(Grid(size=(5, 5), goal=(4, 4)), _three_models(), (0, 0))
    d = json.loads(json.dumps(result.to_dict()))
    assert d["plan_found"] and d["stop_reason"] == "goal" and len(d["steps"]) == 8
    assert set(d["steps"][0]) == {"skill", "params", "model", "predicted"}


# --- property ------------------------------------------------------------------------------------------


def _reachable(grid: Grid, start: tuple[int, ...]) -> bool:
    seen, todo = {start}, deque([start])
    while todo:
        cell = todo.popleft()
        if cell == grid.goal:
            return True
        for m in grid.moves():
            nxt = _add(cell, m)
            if grid.free(nxt) and nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return False


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(3, 6),
    data=st.data(),
    method=st.sampled_from(["ours", "one-queue"]),
)
def test_plans_are_valid_under_the_simulator_when_preconditions_are_exact(n, data, method):
    cells = [(x, y) for x in range(n) for y in range(n)]
    start, goal = data.draw(st.lists(st.sampled_from(cells), min_size=2, max_size=2, unique=True))
    blocked = data.draw(st.frozensets(st.sampled_from([c for c in cells if c not in (start, goal)])))
    grid = Grid(size=(n, n), goal=goal, blocked=blocked)
    band = data.draw(st.integers(0, n))
    # mid is exact but untrusted for y >= band; fast is wrong for x >= band and its precondition knows it.
    models = [
        FakeModel("sim"),
        FakeModel("mid", pre=lambda s, p: s[1] < band),
        FakeModel("fast", pre=lambda s, p: s[0] < band, wrong=lambda s, p: s + 2 * p if s[0] >= band else None),
    ]
    result, trace = _run(grid, models, start, method)
    assert result.plan_found == _reachable(grid, start)
    assert result.stop_reason == ("goal" if result.plan_found else "exhausted")
    if result.plan_found:
        assert _replay_under_exact_model(grid, start, result.steps)
        assert result.cost == len(result.steps)
    assert len(grid.action_calls) == len(set(grid.action_calls))  # deferred actions are never regenerated
    for q in result.stats.expansions:
        cells_q = [c for name, c in trace if name == q]
        assert len(cells_q) == len(set(cells_q))
