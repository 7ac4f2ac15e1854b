"""The hand-written reference plan and the single-skill run of `pipe world`, over a scripted world: which
of the offered parameters each skill takes (worked out by hand), the order of the skills, where a
plan stops, what a run reports, and the checks a single skill passes before anything moves. The
plans in the real world are in tests/test_world.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from world_helpers import START, StandInWorld

from planner import constants as C
from planner import reference_plan as reference_module
from planner.reference_plan import _preference, run_reference_plan, run_single_skill
from planner.skills import SkillError
from planner.state import State
from planner.tasks import Task
from planner.world.world import StepInfo

BOX, DRAWER = Task("rod-in-box"), Task("rod-in-drawer")
# a rod in START's hand, its centre 3 cm along x and 2 cm along y from the hand, the hand closed on it
HELD = State.from_parts([0.5, 0.12, 0.05, 0.3], [0.53, 0.14, 0.05, 0.3 + math.pi / 2], [0.3, 0.15, 0.0115, -0.2],
                        C.ROD_WIDTH)


class ScriptedWorld(StandInWorld):
    """Answers each executed skill with the next of `after` (the observed and true state alike) and
    keeps what it was asked."""

    def __init__(self, after: list[State], goal: bool = True, start: State = START) -> None:
        super().__init__(record=False, start=start)
        self.after, self.goal = list(after), goal
        self.executed: list[tuple[str, np.ndarray]] = []

    def execute(self, skill, params):
        self.executed.append((skill, params))
        s = self.after[len(self.executed) - 1]
        return s, StepInfo(terminated=len(self.executed) % 2 == 1, exec_time_s=1.5 * len(self.executed),
                           wall_time_s=0.01 * len(self.executed), true_state=s)

    def goal_reached(self) -> bool:
        return self.goal


def test_pick_prefers_the_grasp_nearest_the_target_rods_centre():
    a = np.array([0.52, 0.10, 0.01, 0.3])
    assert _preference(BOX, "pick", START, a) == pytest.approx(math.hypot(0.02, 0.02))
    assert _preference(Task("rod-in-box", target_rod=1), "pick", START, a) == pytest.approx(math.hypot(0.22, 0.05))


def test_a_drop_is_scored_by_where_the_held_rod_lands_and_how_far_it_lies_from_the_goals_long_side():
    # a quarter turn of the hand swings the rod's centre from (3, 2) cm off the hand to (-2, 3) cm
    a = np.array([0.6, 0.0, 0.12, 0.3 + math.pi / 2])
    landing = np.array([0.58, 0.03])
    misalignment = abs(0.3 - math.pi / 2)  # the rod turns to 0.3 + pi: 0.3 rad past lying along y, folded
    want = 0.05 * misalignment + float(np.linalg.norm(landing - np.array(C.BOX_CENTER)))
    assert _preference(BOX, "lift-and-drop", HELD, a) == pytest.approx(want)
    # half a radian: the offset turned by 0.5 rad, the rod 0.8 rad off the long side
    a = np.array([0.6, 0.0, 0.12, 0.3 + 0.5])
    c, s = math.cos(0.5), math.sin(0.5)
    landing = np.array([0.6 + 0.03 * c - 0.02 * s, 0.03 * s + 0.02 * c])
    want = 0.05 * 0.8 + float(np.linalg.norm(landing - np.array(C.BOX_CENTER)))
    assert _preference(BOX, "lift-and-drop", HELD, a) == pytest.approx(want)


def test_a_drop_with_nothing_in_hand_lands_at_the_hand_and_counts_as_a_quarter_turn_off():
    a = np.array([0.6, 0.0, 0.12, 0.3])
    want = 0.05 * math.pi / 2 + float(np.linalg.norm(a[:2] - np.array(C.BOX_CENTER)))
    assert _preference(BOX, "lift-and-drop", START, a) == pytest.approx(want)


def test_the_drawer_takes_the_generators_first_offer():
    assert _preference(DRAWER, "open-drawer", START, np.array([0.4, -0.1, 0.06, 1.5, -0.3])) == 0.0


@pytest.fixture
def offers(monkeypatch):
    """The generator stood in for: each skill's offers, the first the worst; records the state and one
    draw of the random generator it is given."""
    seen: list[tuple[str, State, float]] = []
    table = {
        "pick": [np.array([0.56, 0.12, 0.01, 0.3]), np.array([0.50, 0.13, 0.01, 0.3]),
                 np.array([0.47, 0.12, 0.01, 0.3])],
        "lift-and-drop": [np.array([0.6, 0.0, 0.12, 0.3]), np.array([C.BOX_CENTER[0], C.BOX_CENTER[1], 0.12, 0.3])],
    }

    def generate(task, skill, obs, rng, n):
        assert n == C.PARAMS_PER_SKILL
        seen.append((skill, obs, float(rng.random())))
        return list(table.get(skill, []))

    monkeypatch.setattr(reference_module, "generate", generate)
    return table, seen


def test_the_plan_runs_the_tasks_skills_in_order_on_the_preferred_offers_and_reports_each_step(offers):
    table, seen = offers
    world = ScriptedWorld([HELD, START], goal=True)
    run = run_reference_plan(world, BOX, np.int64(5))
    assert world.resets == [("rod-in-box", 5)] and run.task == "rod-in-box"
    assert run.seed == 5 and type(run.seed) is int
    assert [s for s, _ in world.executed] == ["pick", "lift-and-drop"]
    assert world.executed[0][1] is table["pick"][1] and world.executed[1][1] is table["lift-and-drop"][1]
    assert seen[0][1] is START and seen[1][1] is HELD  # each skill generates from the state the last one left
    assert [(o.skill, o.terminated, o.exec_time_s, o.wall_time_s) for o in run.outcomes] == [
        ("pick", True, 1.5, 0.01), ("lift-and-drop", False, 3.0, 0.02)]
    assert run.outcomes[1].params is table["lift-and-drop"][1] and run.outcomes[1].info.true_state is START
    assert run.goal_reached is True and run.final_true is START


def test_the_plan_draws_from_the_seeds_own_generator(offers):
    _, seen = offers

    def draws(seed):
        seen.clear()
        run_reference_plan(ScriptedWorld([HELD, START]), BOX, seed)
        return [d for _, _, d in seen]

    first = draws(5)
    assert draws(5) == first and first[0] != first[1]  # one generator through the plan
    assert draws(6) != first
    assert first[0] == np.random.default_rng(np.random.SeedSequence([5, 7])).random()


def test_the_plan_stops_where_a_skill_has_no_offer_and_reports_the_last_state(offers):
    table, _ = offers
    table.pop("lift-and-drop")
    world = ScriptedWorld([HELD], goal=False)
    run = run_reference_plan(world, BOX, 3)
    assert [o.skill for o in run.outcomes] == ["pick"] and run.final_true is HELD and run.goal_reached is False
    table.pop("pick")
    run = run_reference_plan(ScriptedWorld([]), BOX, 3)
    assert run.outcomes == [] and run.final_true is START


def test_a_single_skill_runs_once_from_the_seeds_start_with_its_parameters_as_given():
    world = ScriptedWorld([HELD], goal=False)
    run = run_single_skill(world, BOX, 4, "pick", (0.5, 0.12, 0.01, 0.3))
    assert world.resets == [("rod-in-box", 4)] and len(world.executed) == 1
    skill, a = world.executed[0]
    assert skill == "pick" and a.dtype == np.float64 and a.tolist() == [0.5, 0.12, 0.01, 0.3]
    assert run.task == "rod-in-box" and run.seed == 4 and run.goal_reached is False and run.final_true is HELD
    assert [(o.skill, o.terminated, o.exec_time_s) for o in run.outcomes] == [("pick", True, 1.5)]


@pytest.mark.parametrize("task, skill, params, message", [
    (BOX, "open-drawer", (0.4, -0.1, 0.06, 1.5, -0.3),
     "open-drawer is not a skill of rod-in-box; choose one of pick, lift-and-drop"),
    (BOX, "pick", (0.75, 0.12, 0.01, 0.3), r"pick parameters \[0.75, 0.12, 0.01, 0.3\] lie outside the workspace "
     r"\(x \(0.2, 0.7\), y \(-0.35, 0.25\), z \(0.0, 0.35\) m\)"),
    (BOX, "pick", (0.5, 0.30, 0.01, 0.3), "outside the workspace"),
    (BOX, "pick", (0.5, 0.12, 0.40, 0.3), "outside the workspace"),
    (DRAWER, "open-drawer", (0.4, -0.1, 0.06, 1.5, -0.40), "outside the workspace"),  # pulled beyond it
    (BOX, "pick", (0.5, 0.12, 0.01, 1e9), r"pick hand yaw 1e\+09 rad lies beyond the wrist's range \(\|yaw\| <= 2.0 "
     r"rad\); give the yaw a half or whole turn nearer 0"),  # a turn the controller would take minutes over
    (BOX, "lift-and-drop", (0.5, 0.12, 0.1, -2.01), "beyond the wrist's range"),
    (BOX, "lift-and-drop", (0.5, 0.12, 0.1, 0.3),
     "lift-and-drop cannot start from the start state of seed 4: its precondition fails"),
])
def test_a_single_skill_is_refused_before_anything_moves(task, skill, params, message):
    world = ScriptedWorld([])
    with pytest.raises(SkillError, match=message):
        run_single_skill(world, task, 4, skill, params)
    assert world.executed == []


def test_a_drawer_pulled_to_the_workspaces_edge_is_allowed():
    world = ScriptedWorld([START], start=START.replace(drawer_x=0.40, drawer_y=C.DRAWER_FRONT_Y_CLOSED, drawer_z=0.045))
    run_single_skill(world, DRAWER, 4, "open-drawer", (0.4, -0.1, 0.06, 1.5, C.WORKSPACE_Y[0]))
    assert [s for s, _ in world.executed] == ["open-drawer"]
