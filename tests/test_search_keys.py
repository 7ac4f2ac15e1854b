"""The search's epsilon and queue selection, its refusals, and the value semantics of actions and
nodes; on the integer grid of test_search.py, with expansion traces worked out by hand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_search import FakeModel, Grid, _run

from planner.methods import method_spec
from planner.search import Action, plan


def test_epsilon_makes_the_single_queue_greedy():
    # One queue, w0 = 1, line 0..4, goal 4; a step costs 1, a jump (+2) costs 5. Key eps*h + g.
    # eps = 1 (A*): f(1) = 3 + 1 = 4 < f(jump to 2) = 2 + 5 = 7, so the steps win: expand 0, 1, 2, 3; cost 4.
    # eps = 10: from 0, step to 1 has key 30 + 1 = 31, jump to 2 has 20 + 5 = 25, so 2 goes first; from 2,
    # jump to 4 has 0 + 10 = 10 < step to 3 at 10 + 6 = 16, so 4 is popped next: two jumps, cost 10.
    grid = Grid(size=(5,), goal=(4,), jump_cost=5.0)
    astar, trace = _run(grid, [FakeModel("sim")], (0,), "one-queue", weights=(1.0,), epsilon=1.0)
    assert [c for _, c in trace] == [(0,), (1,), (2,), (3,)]
    assert [s.skill for s in astar.steps] == ["step"] * 4 and astar.cost == 4.0
    grid = Grid(size=(5,), goal=(4,), jump_cost=5.0)
    greedy, trace = _run(grid, [FakeModel("sim")], (0,), "one-queue", weights=(1.0,), epsilon=10.0)
    assert [c for _, c in trace] == [(0,), (2,)]
    assert [s.skill for s in greedy.steps] == ["jump", "jump"] and greedy.cost == 10.0
    # eps = 0.1 (almost uniform cost): the jump to 2 (key 0.2 + 5) waits until every cell with g < 5 is out
    grid = Grid(size=(5,), goal=(4,), jump_cost=5.0)
    flat, trace = _run(grid, [FakeModel("sim")], (0,), "one-queue", weights=(1.0,), epsilon=0.1)
    assert [c for _, c in trace] == [(0,), (1,), (2,), (3,)] and flat.cost == 4.0


def test_epsilon_scales_h_in_both_keys_and_moves_the_anchor_turn():
    # Line 0..4, goal 4, w = (3, 2), fast trusted everywhere; on the straight path g = x, h = 4 - x.
    # Anchor key 3 eps h + g, fast key 2 (eps h + g).
    #   eps = 1:   anchor 12 - 2x, fast 8: the anchor is first strictly smaller at x = 3.
    #   eps = 0.5: anchor 6 - x/2, fast 4 + x: the anchor wins from x = 2 (5 < 6), and again at x = 3
    #              (4.5 < 7); then it pops the goal.
    #   eps = 2:   anchor 24 - 5x, fast 16 - 2x: anchor from x = 3 (9 < 10).
    grid = Grid(size=(5,), goal=(4,))
    expected = {
        1.0: [("fast", (0,)), ("fast", (1,)), ("fast", (2,)), ("anchor", (3,))],
        0.5: [("fast", (0,)), ("fast", (1,)), ("anchor", (2,)), ("anchor", (3,))],
        2.0: [("fast", (0,)), ("fast", (1,)), ("fast", (2,)), ("anchor", (3,))],
    }
    for eps, trace_want in expected.items():
        result, trace = _run(grid, [FakeModel("sim"), FakeModel("fast")], (0,), weights=(3.0, 2.0), epsilon=eps)
        assert trace == trace_want, eps
        assert result.plan_found and result.cost == 4.0
        # the anchor's full expansion also gives each action the fastest trusted model
        assert [s.model for s in result.steps] == ["fast"] * 4


def test_epsilon_of_zero_is_uniform_cost_search():
    # eps = 0 ignores h: with w0 = 1 the key is g, so cells are expanded in order of distance from the
    # start, ties first-in first-out (+1 is generated before -1): 2, then 3 and 1 (g 1), then 4 and 0 (g 2),
    # then the goal 5 (g 3).
    grid = Grid(size=(6,), goal=(5,))
    result, trace = _run(grid, [FakeModel("sim")], (2,), "one-queue", weights=(1.0,), epsilon=0.0)
    assert [c for _, c in trace] == [(2,), (3,), (1,), (4,), (0,)]
    assert result.cost == 3.0


def test_ties_between_cheap_queues_go_to_the_lower_index():
    # w = (10, 1, 1): mid and fast keys are equal everywhere (h + g = 4 on the path), the anchor's
    # (10 h + g) is larger; the tie goes to mid (queue 1), which predicts everything itself.
    grid = Grid(size=(5,), goal=(4,))
    sim, mid, fast = FakeModel("sim"), FakeModel("mid"), FakeModel("fast")
    result, trace = _run(grid, [sim, mid, fast], (0,), weights=(10.0, 1.0, 1.0))
    assert trace == [("mid", (0,)), ("mid", (1,)), ("mid", (2,)), ("mid", (3,))]
    assert [s.model for s in result.steps] == ["mid"] * 4
    assert fast.predict_calls == [] and sim.predict_calls == []
    assert result.stats.expansions == {"anchor": 0, "mid": 4, "fast": 0}
    # with fast's weight a hair lower, fast takes over
    _, trace = _run(Grid(size=(5,), goal=(4,)), [FakeModel("sim"), FakeModel("mid"), FakeModel("fast")], (0,),
                    weights=(10.0, 1.0, 0.99))
    assert [q for q, _ in trace] == ["fast"] * 4


def test_costs_must_not_be_negative():
    # a zero-cost jump is allowed (and, being free, taken: 0 -> 2 -> 4 at cost 0)
    result, _ = _run(Grid(size=(5,), goal=(4,), jump_cost=0.0), [FakeModel("sim")], (0,), "one-queue",
                     weights=(1.0,))
    assert result.plan_found and result.cost == 0.0 and [s.skill for s in result.steps] == ["jump", "jump"]
    for bad in (-1.0, -1e-9, float("nan")):
        with pytest.raises(ValueError, match="costs must be >= 0"):
            _run(Grid(size=(5,), goal=(4,), jump_cost=bad), [FakeModel("sim")], (0,), "one-queue", weights=(1.0,))


def test_model_names_must_be_unique_and_models_given():
    grid = Grid(size=(3,), goal=(2,))
    with pytest.raises(ValueError, match="unique"):
        plan(grid, [FakeModel("sim"), FakeModel("sim")], np.array([0.0]), "ours", weights=(1.0, 1.0), epsilon=1.0)
    with pytest.raises(ValueError, match="unique"):
        plan(grid, [FakeModel("a"), FakeModel("b"), FakeModel("a")], np.array([0.0]), "one-queue",
             weights=(1.0, 1.0, 1.0), epsilon=1.0)
    with pytest.raises(ValueError, match="at least one model"):
        plan(grid, [], np.array([0.0]), "ours", weights=(), epsilon=1.0)
    with pytest.raises(TypeError, match="1-D"):
        plan(grid, [FakeModel("sim")], np.zeros((1, 1)), "ours", weights=(1.0,), epsilon=1.0)


def test_random_model_and_single_model_methods_use_the_anchor_only():
    for method in ("random-model", "simulator-only", "analytical-only", "one-queue"):
        result, trace = _run(Grid(size=(5,), goal=(4,)), [FakeModel("sim"), FakeModel("mid"), FakeModel("fast")],
                             (0,), method)
        assert set(result.stats.expansions) == {"anchor"} and {q for q, _ in trace} == {"anchor"}, method
    spec = method_spec("ours")
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.multi_queue = False  # type: ignore[misc]


def test_precondition_time_is_measured_with_the_given_clock():
    # Each precondition call advances the clock by 0.25 s, each predicted action by 1 s. One queue, line
    # 0..2, goal 2: expanding 0 and 1 calls fast's precondition once each (2 calls, 0.5 s), and predicts
    # 1 and 2 actions.
    clock = [0.0]

    class Timed(FakeModel):
        def precondition(self, skill, states, params):
            clock[0] += 0.25
            return super().precondition(skill, states, params)

    fast = Timed("fast", clock=clock)
    result, _ = _run(Grid(size=(3,), goal=(2,)), [FakeModel("sim"), fast], (0,), "one-queue",
                     clock=lambda: clock[0])
    assert result.stats.precondition_calls == 2 and result.stats.precondition_evals == 3
    assert result.stats.time_in_precondition_s == 0.5
    assert result.stats.time_in_model_s == {"sim": 0.0, "fast": 3.0}
    assert result.stats.planning_time_s == 3.5
    # no preconditions, no time in them
    result, _ = _run(Grid(size=(3,), goal=(2,)), [FakeModel("sim", clock=clock)], (0,), "simulator-only",
                     clock=lambda: clock[0])
    assert result.stats.time_in_precondition_s == 0.0 and result.stats.planning_time_s == 3.0


def test_actions_compare_by_value_and_are_read_only():
    a, b = Action("step", [1, 0]), Action("step", np.array([1.0, 0.0]))
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != Action("jump", [1, 0]) and a != Action("step", [1, 1]) and a != "step"
    assert a.params.dtype == np.float64 and a.params.shape == (2,)
    assert Action("step", [[1.0, 2.0]]).params.shape == (2,)
    with pytest.raises(ValueError):
        a.params[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.skill = "jump"  # type: ignore[misc]
    src = np.array([1.0, 2.0])
    c = Action("step", src)
    src[0] = 9.0
    assert c.params.tolist() == [1.0, 2.0]  # a copy, not a view of the caller's array


def test_plan_states_are_read_only_copies():
    start = np.array([0.0])
    seen: list[np.ndarray] = []
    grid = Grid(size=(3,), goal=(2,))
    result = plan(grid, [FakeModel("sim")], start, "one-queue", weights=(1.0,), epsilon=1.0,
                  on_expand=lambda q, s: seen.append(s))
    assert result.plan_found and len(result.steps) == 2
    for s in [st.predicted for st in result.steps] + seen:
        with pytest.raises(ValueError):
            s[0] = 7.0
    start[0] = 1.0  # the caller's start stays the caller's
    assert seen[0].tolist() == [0.0]


def test_an_equal_cost_path_does_not_reconnect():
    # 2x2 grid, goal (1, 1), one queue, f = h + g = 2 everywhere on the way. Expand (0,0): (1,0) then
    # (0,1). Expand (1,0): (1,1) with g 2. Expand (0,1): (1,1) again with g 2, not better: it keeps its
    # parent (1,0), so the plan is +x then +y.
    result, trace = _run(Grid(size=(2, 2), goal=(1, 1)), [FakeModel("sim")], (0, 0), "one-queue", weights=(1.0,))
    assert [c for _, c in trace] == [(0, 0), (1, 0), (0, 1)]
    assert [s.params.tolist() for s in result.steps] == [[1.0, 0.0], [0.0, 1.0]]
    assert (result.stats.duplicates, result.stats.reconnections) == (3, 0)


def test_a_cheap_queue_that_deferred_a_node_stays_closed_for_it_after_a_reconnection():
    # Line 0..4, goal 9 (unreachable, h = 9 - x), eps 10, w = (10, 1); step costs 1, jump (+2) costs 5;
    # fast has no precondition at x = 2. Fast keys 10 h + g; anchor keys 100 h + g.
    # fast pops 0 (90): 1 (g 1, key 81), 2 by jump (g 5, key 75). fast pops 2 (75): defers all three
    # actions, 2 is closed for fast only. fast pops 1 (81): 2 again with g 2, a reconnection, pushed to
    # the anchor only; 3 by jump (g 6, key 66). fast pops 3 (66) and 4 (57), then is empty. The anchor
    # pops 2 (702) and expands its three deferred actions with the simulator. Then nothing is open.
    grid = Grid(size=(5,), goal=(9,), jump_cost=5.0)
    sim = FakeModel("sim")
    fast = FakeModel("fast", pre=lambda s, p: s[0] != 2)
    result, trace = _run(grid, [sim, fast], (0,), weights=(10.0, 1.0), epsilon=10.0)
    assert trace == [("fast", (0,)), ("fast", (2,)), ("fast", (1,)), ("fast", (3,)), ("fast", (4,)),
                     ("anchor", (2,))]
    assert result.stop_reason == "exhausted" and result.stats.reconnections >= 1
    assert [p.tolist() for _, _, p in sim.predict_calls] == [[[1.0], [-1.0]], [[2.0]]]  # steps, then the jump


def test_timeout_is_reached_when_the_elapsed_time_equals_it_and_times_are_relative():
    # As test_search's timeout test, with the clock starting at 100 s: 1 s for expanding 0, 2 s for 1;
    # at the third pop exactly 3 s have passed, which is the timeout.
    clock = [100.0]
    models = [FakeModel("sim", clock=clock), FakeModel("fast")]
    result, trace = _run(Grid(size=(20,), goal=(19,)), models, (0,), "simulator-only", timeout_s=3.0,
                         clock=lambda: clock[0])
    assert result.stop_reason == "timeout" and trace == [("anchor", (0,)), ("anchor", (1,))]
    assert result.stats.planning_time_s == 3.0
    assert result.stats.time_in_model_s == {"sim": 3.0, "fast": 0.0}


def test_the_default_seed_is_zero():
    grid = Grid(size=(6, 6), goal=(5, 5))
    models = [FakeModel("sim"), FakeModel("mid"), FakeModel("fast")]
    a = plan(grid, models, np.zeros(2), "random-model", weights=(1.0, 1.0, 1.0), epsilon=1.0)
    b = plan(grid, models, np.zeros(2), "random-model", weights=(1.0, 1.0, 1.0), epsilon=1.0, seed=0)
    c = plan(grid, models, np.zeros(2), "random-model", weights=(1.0, 1.0, 1.0), epsilon=1.0, seed=1)
    assert a.stats.model_evals == b.stats.model_evals
    assert [s.model for s in a.steps] == [s.model for s in b.steps] != [s.model for s in c.steps]
