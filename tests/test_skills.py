"""Skill preconditions, generators and termination tests, on hand-made states."""

import math

import numpy as np
import pytest
from conftest import make_state

from planner import constants as C
from planner.skills import SkillError, check_params, generate, precondition, terminated
from planner.state import State
from planner.tasks import Task

DRAWER_CLOSED = (0.40, C.DRAWER_FRONT_Y_CLOSED, 0.045)


def test_pick_rejects_rod_within_half_length_of_gripper(box_task):
    s = make_state(ee=(0.5, 0.12, 0.05, 0.0))  # hand right at rod0
    assert not precondition(box_task, "pick", s, [0.3, 0.15, 0.0115, math.pi / 2])
    far = make_state(ee=(0.5, 0.12, 0.25, 0.0))
    assert precondition(box_task, "pick", far, [0.5, 0.12, 0.0115, math.pi / 2])


def test_pick_rejects_fingers_landing_on_other_rod(box_task):
    # rod1 parallel to rod0, 4 cm away: the open fingers across rod0 would land on it
    s = make_state(rod0=(0.5, 0.10, 0.0115, 0.0), rod1=(0.54, 0.10, 0.0115, 0.0))
    assert not precondition(box_task, "pick", s, [0.5, 0.10, 0.0115, math.pi / 2])
    s_far = make_state(rod0=(0.5, 0.10, 0.0115, 0.0), rod1=(0.62, 0.10, 0.0115, 0.0))
    assert precondition(box_task, "pick", s_far, [0.5, 0.10, 0.0115, math.pi / 2])


def test_lift_and_drop_needs_rod_in_hand(box_task):
    empty = make_state(ee=(0.45, 0.0, 0.10, 0.0), width=0.02)
    assert not precondition(box_task, "lift-and-drop", empty, [0.43, -0.127, 0.18, 0.0])
    held = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), width=C.ROD_WIDTH)
    assert precondition(box_task, "lift-and-drop", held, [0.43, -0.127, 0.18, 0.0])
    opened = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), width=0.07)  # near a rod but not closed on it
    assert not precondition(box_task, "lift-and-drop", opened, [0.43, -0.127, 0.18, 0.0])


def test_open_drawer_rejects_rod_in_hand_or_open_drawer(drawer_task):
    params = [0.41, 0.13, 0.055, math.pi / 2, -0.02]
    free = make_state(rod0=(0.4, -0.25, 0.0115, 0.0), rod1=(0.3, -0.25, 0.0115, 0.0), drawer=DRAWER_CLOSED)
    assert precondition(drawer_task, "open-drawer", free, params)
    held = free.replace(ee_x=0.4, ee_y=-0.25, ee_z=0.0115, gripper_width=C.ROD_WIDTH)
    assert not precondition(drawer_task, "open-drawer", held, params)
    opened = free.replace(drawer_y=0.0)
    assert not precondition(drawer_task, "open-drawer", opened, params)


def test_open_drawer_not_a_box_skill(box_task):
    assert not precondition(box_task, "open-drawer", make_state(), [0.41, 0.13, 0.055, math.pi / 2, -0.02])


@pytest.mark.parametrize("skill, params", [
    ("pick", [0.80, 0.10, 0.0115, 0.0]),
    ("pick", [0.50, -0.50, 0.0115, 0.0]),
    ("lift-and-drop", [0.10, -0.127, 0.18, 0.0]),
    ("open-drawer", [0.41, 0.13, 0.055, math.pi / 2, -0.60]),  # pulls out of the workspace
])
def test_targets_outside_workspace_are_rejected(drawer_task, skill, params):
    s = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), width=C.ROD_WIDTH, drawer=DRAWER_CLOSED) \
        if skill == "lift-and-drop" else make_state(drawer=DRAWER_CLOSED)
    assert not precondition(drawer_task, skill, s, params)


def test_generated_parameters_satisfy_preconditions(box_task, drawer_task):
    rng = np.random.default_rng(0)
    for task in (box_task, drawer_task):
        for seed in range(10):
            start = task.sample_start(np.random.default_rng(seed))
            (x0, y0, t0), (x1, y1, t1) = start.rods
            drawer = DRAWER_CLOSED if task.has_drawer else (0, 0, 0)
            s = make_state(rod0=(x0, y0, 0.0115, t0), rod1=(x1, y1, 0.0115, t1), drawer=drawer)
            skill = task.skills[0]
            cands = generate(task, skill, s, rng)
            assert 1 <= len(cands) <= C.PARAMS_PER_SKILL
            assert all(precondition(task, skill, s, c) for c in cands)


def test_pick_grasps_across_the_narrow_axis(box_task):
    s = make_state(rod0=(0.5, 0.12, 0.0115, 0.3))
    cands = generate(box_task, "pick", s, np.random.default_rng(0))
    for c in cands:
        # hand yaw is the rod yaw turned by a quarter, folded into [-pi/2, pi/2)
        assert abs(math.sin(c[3] - 0.3)) == pytest.approx(1.0, abs=1e-9)
        # the grasp point lies on the rod's long axis, within its length
        d = np.array(c[:2]) - np.array([0.5, 0.12])
        axis = np.array([-math.sin(0.3), math.cos(0.3)])
        assert abs(d @ np.array([axis[1], -axis[0]])) < 1e-9 and abs(d @ axis) <= C.ROD_LENGTH / 2


def test_drop_parameters_put_the_rod_centre_near_the_goal(box_task):
    # hand holding rod0 at an end: the drop target must compensate the offset
    ee = (0.5, 0.12 + 0.0825, 0.0115, math.pi / 2)
    s = make_state(ee=ee, rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    for c in generate(box_task, "lift-and-drop", s, np.random.default_rng(1)):
        delta = c[3] - ee[3]
        r = np.array([0.0, -0.0825])
        r_new = np.array([math.cos(delta) * r[0] - math.sin(delta) * r[1], math.sin(delta) * r[0] + math.cos(delta) * r[1]])
        rod_after = np.array(c[:2]) + r_new
        assert np.all(np.abs(rod_after - np.array(C.BOX_CENTER)) <= C.DROP_RECT_HALF + 1e-9)
        assert c[2] == C.DROP_HEIGHT


def test_open_drawer_parameters_follow_the_front(drawer_task):
    s = make_state(drawer=DRAWER_CLOSED, rod0=(0.4, -0.25, 0.0115, 0.0), rod1=(0.3, -0.25, 0.0115, 0.0))
    for c in generate(drawer_task, "open-drawer", s, np.random.default_rng(2)):
        assert c[0] == pytest.approx(0.40 + 0.01)
        assert c[1] == pytest.approx(C.DRAWER_FRONT_Y_CLOSED + 0.02)
        assert c[2] == pytest.approx(C.DRAWER_FLOOR_Z + 0.04)
        assert C.Y_OPEN_RANGE[0] <= c[1] - c[4] <= C.Y_OPEN_RANGE[1]


def test_termination_conditions():
    p = np.array([0.5, 0.1, 0.0115, 0.2])
    assert terminated("pick", p, np.array([0.5, 0.1, 0.0115]), 0.2, C.ROD_WIDTH)
    assert terminated("pick", p, np.array([0.5, 0.1, 0.0115]), 0.2 + math.pi, C.ROD_WIDTH)  # symmetric hand
    assert not terminated("pick", p, np.array([0.52, 0.1, 0.0115]), 0.2, C.ROD_WIDTH)
    assert not terminated("pick", p, np.array([0.5, 0.1, 0.0115]), 0.4, C.ROD_WIDTH)
    assert not terminated("pick", p, np.array([0.5, 0.1, 0.0115]), 0.2, 0.05)  # not closed
    assert terminated("lift-and-drop", p, np.array([0.5, 0.1, 0.0115]), 0.2, 0.06)
    assert not terminated("lift-and-drop", p, np.array([0.5, 0.1, 0.0115]), 0.2, 0.02)
    od = np.array([0.41, 0.13, 0.055, math.pi / 2, -0.02])
    assert terminated("open-drawer", od, np.array([0.41, -0.02, 0.055]), math.pi / 2, 0.07)
    assert not terminated("open-drawer", od, np.array([0.41, 0.13, 0.055]), math.pi / 2, 0.07)


def test_bad_parameters_are_user_errors():
    with pytest.raises(SkillError):
        check_params("jump", [1, 2, 3])
    with pytest.raises(SkillError):
        check_params("pick", [1, 2, 3])
    with pytest.raises(SkillError):
        check_params("pick", [1, 2, float("nan"), 0])


def test_goal_tests_use_the_true_box_orientation(box_task):
    cx, cy = C.BOX_CENTER
    inside_long = make_state(rod0=(cx + 0.09, cy, 0.02, math.pi / 2))  # 9 cm along x: inside (box is 21 cm in x)
    assert box_task.is_goal(inside_long)
    outside_short = make_state(rod0=(cx, cy + 0.09, 0.02, math.pi / 2))  # 9 cm along y: outside (17.2 cm in y)
    assert not box_task.is_goal(outside_short)
    on_wall = make_state(rod0=(cx, cy, 0.12, math.pi / 2))
    assert not box_task.is_goal(on_wall)


def test_drawer_goal_needs_open_drawer_and_rod_inside(drawer_task):
    open_front = (0.40, -0.03, 0.045)
    rod_in = (0.40, 0.05, 0.026, math.pi / 2)
    assert drawer_task.is_goal(make_state(rod0=rod_in, drawer=open_front))
    assert not drawer_task.is_goal(make_state(rod0=rod_in, drawer=DRAWER_CLOSED))
    assert not drawer_task.is_goal(make_state(rod0=(0.40, -0.10, 0.0115, 0.0), drawer=open_front))


def test_heuristics_decrease_towards_the_goal(box_task, drawer_task):
    far = make_state(rod0=(0.5, 0.12, 0.0115, 0.0))
    near = make_state(rod0=(C.BOX_CENTER[0], C.BOX_CENTER[1], 0.02, 0.0))
    assert box_task.heuristic(near) < box_task.heuristic(far)
    closed = make_state(rod0=(0.4, -0.25, 0.0115, 0.0), drawer=DRAWER_CLOSED)
    opened = closed.replace(drawer_y=-0.03)
    assert drawer_task.heuristic(opened) < drawer_task.heuristic(closed)


def test_state_layout_is_validated():
    with pytest.raises(ValueError):
        State(np.zeros(3))
    with pytest.raises(ValueError):
        State(np.full(16, np.nan))
    s = make_state()
    with pytest.raises(ValueError):
        s.vec[0] = 1.0  # read-only


def test_unknown_task_is_a_user_error():
    from planner.tasks import TaskError

    with pytest.raises(TaskError):
        Task("rod-in-sock")
