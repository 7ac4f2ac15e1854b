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


def _grasp_offsets(cands, rod):
    """Each candidate's position along the rod's long axis, and its distance from that axis."""
    x, y, _, yaw = rod
    axis = np.array([-math.sin(yaw), math.cos(yaw)])
    d = np.array([c[:2] for c in cands]) - np.array([x, y])
    return d @ axis, d @ np.array([axis[1], -axis[0]])


def test_pick_offers_the_originals_grasps(box_task):
    rod = (0.5, 0.12, 0.0115, 0.3)
    s = make_state(rod0=rod)
    cands = generate(box_task, "pick", s, np.random.default_rng(0), n=10)
    along, across = _grasp_offsets(cands, rod)
    # the centre and 1 cm from each end (+-8.25 cm), on the long axis; each at one or two hand yaws
    assert sorted(set(np.round(along, 6))) == [-0.0825, 0.0, 0.0825]
    assert np.allclose(across, 0.0, atol=1e-9)
    for c in cands:  # across the narrow axis: the hand turned a quarter from the rod
        assert abs(math.sin(c[3] - 0.3)) == pytest.approx(1.0, abs=1e-9)
        assert abs(c[3]) <= C.HAND_YAW_LIMIT


def test_pick_drops_grasps_whose_fingers_land_on_the_other_rod(box_task):
    # rod0 along y; rod1 along x, beside rod0's +y end, starting 4 cm from rod0's axis: the open
    # fingers of the grasp at that end reach 4.6 cm out, onto rod1; the others stay clear
    rod0 = (0.5, 0.10, 0.0115, 0.0)
    s = make_state(rod0=rod0, rod1=(0.5 + 0.04 + C.ROD_LENGTH / 2, 0.10 + 0.0825, 0.0115, math.pi / 2))
    along, _ = _grasp_offsets(generate(box_task, "pick", s, np.random.default_rng(0), n=10), rod0)
    assert len(along) > 0 and not np.any(np.isclose(along, 0.0825)) and np.any(np.isclose(along, 0.0))


def test_pick_needs_the_rod_on_a_surface(box_task):
    lying = make_state(rod0=(0.5, 0.12, 0.0115, 0.0))
    assert precondition(box_task, "pick", lying, [0.5, 0.12, 0.0115, math.pi / 2])
    leaning = make_state(rod0=(0.5, 0.12, 0.05, 0.0))  # its centre 5 cm up: propped on a wall
    assert not precondition(box_task, "pick", leaning, [0.5, 0.12, 0.05, math.pi / 2])
    assert generate(box_task, "pick", leaning, np.random.default_rng(0)) == []
    just = make_state(rod0=(0.5, 0.12, C.PICK_MAX_ROD_Z, 0.0))
    assert precondition(box_task, "pick", just, [0.5, 0.12, C.PICK_MAX_ROD_Z, math.pi / 2])


def test_drop_generator_does_not_move_its_target_with_the_rod_offset(box_task):
    # the same hand holding rod0 at its centre or at one end: the hand's targets are the same
    ee = (0.5, 0.12, 0.0115, math.pi / 2)
    centre = make_state(ee=ee, rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    end = make_state(ee=ee, rod0=(0.5, 0.12 - 0.0825, 0.0115, 0.0), width=C.ROD_WIDTH)
    a = generate(box_task, "lift-and-drop", centre, np.random.default_rng(1))
    b = generate(box_task, "lift-and-drop", end, np.random.default_rng(1))
    assert len(a) == C.PARAMS_PER_SKILL and np.array_equal(np.array(a), np.array(b))
    for c in a:  # the hand within 1.72 cm of the box centre, at the drop height, along the box's long side
        assert math.hypot(c[0] - C.BOX_CENTER[0], c[1] - C.BOX_CENTER[1]) <= 0.0172 + 1e-12
        assert c[2] == C.DROP_HEIGHT
        folded = (c[3] + math.pi / 2) % math.pi - math.pi / 2
        assert abs(folded) <= 0.1 + 1e-12


def test_drop_yaw_spread_is_a_setting(box_task):
    s = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    wide = generate(box_task, "lift-and-drop", s, np.random.default_rng(3), n=40, drop_yaw_spread=math.pi / 2)
    folded = np.abs((np.array([c[3] for c in wide]) + math.pi / 2) % math.pi - math.pi / 2)
    assert len(wide) == 40 and folded.max() > 0.5  # 40 draws over +-90 degrees: some far beyond 0.1 rad
    zero = generate(box_task, "lift-and-drop", s, np.random.default_rng(3), drop_yaw_spread=0.0)
    assert all(abs((c[3] + math.pi / 2) % math.pi - math.pi / 2) < 1e-12 for c in zero)


def test_drawer_drops_aim_at_the_opened_part(drawer_task):
    front = (0.40, -0.01, 0.045)  # opened 12 cm: the part in front of the chest is y in [0, 0.17]
    s = make_state(ee=(0.4, -0.25, 0.0115, math.pi / 2), rod0=(0.4, -0.25, 0.0115, 0.0), width=C.ROD_WIDTH,
                   drawer=front)
    cands = generate(drawer_task, "lift-and-drop", s, np.random.default_rng(0))
    assert cands
    mid = ((front[1] + C.DRAWER_WALL) + C.CHEST_FRONT_Y) / 2
    for c in cands:
        assert math.hypot(c[0] - front[0], c[1] - mid) <= C.DROP_RADIUS + 1e-12


def test_open_drawer_parameters_follow_the_front(drawer_task):
    s = make_state(drawer=DRAWER_CLOSED, rod0=(0.4, -0.25, 0.0115, 0.0), rod1=(0.3, -0.25, 0.0115, 0.0))
    cands = generate(drawer_task, "open-drawer", s, np.random.default_rng(2))
    assert len(cands) == C.PARAMS_PER_SKILL
    for c in cands:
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


def test_box_goal_needs_the_whole_footprint_inside_and_lying_flat(box_task):
    cx, cy = C.BOX_CENTER
    flat = C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2
    # along x (the box's 21 cm side), 1 cm off centre: ends 1.25 - 1 = 0.25 cm from the walls
    assert box_task.is_goal(make_state(rod0=(cx + 0.01, cy, flat, math.pi / 2)))
    # 2 cm off centre: an end 0.75 cm into the wall, so over the rim
    assert not box_task.is_goal(make_state(rod0=(cx + 0.02, cy, flat, math.pi / 2)))
    # along y (17.2 cm) the 18.5 cm rod cannot lie inside at all
    assert not box_task.is_goal(make_state(rod0=(cx, cy, flat, 0.0)))
    # one end on the rim: its centre 7.7-9 cm up, inside the footprint (passed the old z <= 0.09 test)
    assert not box_task.is_goal(make_state(rod0=(cx + 0.005, cy, 0.08, math.pi / 2)))
    assert not box_task.is_goal(make_state(rod0=(cx, cy, flat + C.FLAT_Z_TOL + 0.001, math.pi / 2)))
    # 45 degrees: spans 14.7 cm in x and y, fits the 21 x 17.2 cm floor
    assert box_task.is_goal(make_state(rod0=(cx, cy, flat, math.pi / 4)))


def test_drawer_goal_needs_open_drawer_and_rod_lying_inside(drawer_task):
    open_front = (0.40, -0.03, 0.045)
    flat = C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2
    rod_in = (0.40, 0.08, flat, math.pi / 2)  # along x, 11 cm behind the front
    assert drawer_task.is_goal(make_state(rod0=rod_in, drawer=open_front))
    assert not drawer_task.is_goal(make_state(rod0=rod_in, drawer=DRAWER_CLOSED))
    assert not drawer_task.is_goal(make_state(rod0=(0.40, -0.10, 0.0115, 0.0), drawer=open_front))
    # leaning on the drawer front or across the chest edge: raised 3-6 cm
    assert not drawer_task.is_goal(make_state(rod0=(0.40, 0.0, 0.06, 0.0), drawer=open_front))
    assert not drawer_task.is_goal(make_state(rod0=(0.40, 0.17, 0.088, 0.0), drawer=open_front))
    # along y, 2 cm behind the front: its near end through the front panel
    assert not drawer_task.is_goal(make_state(rod0=(0.40, -0.03 + 0.02 + 0.0925 - 0.03, flat, 0.0), drawer=open_front))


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
