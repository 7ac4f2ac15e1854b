"""Skill preconditions, generators and termination tests, on hand-made states."""

import math

import numpy as np
import pytest
from conftest import make_state

from planner import constants as C
from planner.geometry import rod_rect
from planner.skills import (SkillError, check_params, check_reach, drawer_open, drop_misalignment, generate, holding, in_workspace,
                            nearest_rod, precondition, reachable_hand_yaw, rods_near_gripper, terminated)
from planner.state import State, fold_half_turn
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
    with pytest.raises(SkillError, match=rf"^{skill} parameters .* lie outside the workspace \(x \(0.2, 0.7\)"):
        check_reach(skill, params)


@pytest.mark.parametrize("skill, params", [
    ("pick", [0.5, 0.12, 0.0115, C.HAND_YAW_LIMIT]), ("lift-and-drop", [0.43, -0.127, 0.18, -C.HAND_YAW_LIMIT]),
    ("open-drawer", [0.41, 0.13, 0.055, C.HAND_YAW_LIMIT, 0.0])])
def test_a_hand_yaw_beyond_the_wrists_range_is_out_of_reach(drawer_task, skill, params):
    s = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), width=C.ROD_WIDTH, drawer=DRAWER_CLOSED) \
        if skill == "lift-and-drop" else make_state(drawer=DRAWER_CLOSED)
    assert precondition(drawer_task, skill, s, params)  # the range's ends are in it
    assert check_reach(skill, params).tolist() == params
    beyond = [*params[:3], params[3] * 1.001, *params[4:]]
    assert not precondition(drawer_task, skill, s, beyond)
    with pytest.raises(SkillError, match=f"{skill} hand yaw .* rad lies beyond the wrist's range"):
        check_reach(skill, beyond)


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


# --- the helpers the preconditions and generators are built on, worked by hand --------------------


@pytest.mark.parametrize("yaw, folded", [
    (0.0, 0.0), (0.3, 0.3), (-0.3, -0.3), (math.pi / 2, -math.pi / 2), (-math.pi / 2, -math.pi / 2),
    (math.pi, 0.0), (2.0, 2.0 - math.pi), (-2.0, math.pi - 2.0), (7.0, 7.0 - 2 * math.pi),
])
def test_fold_half_turn_lands_in_the_half_open_quarter_turns(yaw, folded):
    assert fold_half_turn(yaw) == pytest.approx(folded, abs=1e-12)


def test_the_workspace_includes_its_bounds_and_checks_z_only_when_given():
    (x0, x1), (y0, y1), (z0, z1) = C.WORKSPACE_X, C.WORKSPACE_Y, C.WORKSPACE_Z
    for x, y in ((x0, y0), (x1, y1), (x0, y1), (x1, y0)):
        assert in_workspace(x, y) and in_workspace(x, y, z0) and in_workspace(x, y, z1)
    mid = ((x0 + x1) / 2, (y0 + y1) / 2)
    for x, y in ((x0 - 1e-9, mid[1]), (x1 + 1e-9, mid[1]), (mid[0], y0 - 1e-9), (mid[0], y1 + 1e-9)):
        assert not in_workspace(x, y) and not in_workspace(x, y, z0)
    assert not in_workspace(*mid, z0 - 1e-9) and not in_workspace(*mid, z1 + 1e-9)
    assert in_workspace(*mid, None)


def test_a_rod_is_at_the_hand_strictly_within_half_its_length():
    half = C.ROD_LENGTH / 2
    at_bound = make_state(ee=(0.0, 0.0, 0.0, 0.0), rod0=(half, 0.0, 0.0, 0.0), rod1=(0.0, 0.0, half - 1e-9, 0.0))
    assert rods_near_gripper(at_bound) == [1]


def test_the_rod_in_hand_is_the_nearer_in_the_plane_and_only_with_the_gripper_closed():
    # both rods within l/2 of the hand; rod1 nearer in the plane although rod0 is nearer in 3-D and
    # nearer by |rod + ee| (the sum a sign slip would take)
    ee = (0.5, 0.1, 0.02, 0.0)
    s = make_state(ee=ee, rod0=(0.5, 0.04, 0.02, 0.0), rod1=(0.54, 0.1, 0.08, 0.0), width=C.ROD_WIDTH)
    assert rods_near_gripper(s) == [0, 1] and holding(s) == 1
    s2 = make_state(ee=ee, rod0=(0.47, 0.1, 0.02, 0.0), rod1=(0.5, 0.17, 0.02, 0.0), width=C.ROD_WIDTH)
    assert holding(s2) == 0
    assert holding(s.replace(gripper_width=C.W_OPEN)) is None  # at the open width: open
    assert holding(s.replace(gripper_width=C.W_OPEN - 1e-6)) == 1


def _centre_line(x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """The ends of a rod's centre line: the middles of its footprint's short sides."""
    c = rod_rect(x, y, yaw).corners()
    return (c[0] + c[1]) / 2, (c[2] + c[3]) / 2


def _misalignment_from_x(rod_yaw: float) -> float:
    """The angle (0..pi/2) between a rod's long side, from its footprint, and the world x axis."""
    a, b = _centre_line(0.0, 0.0, rod_yaw)
    long_side = a - b
    return math.acos(abs(long_side[0]) / np.linalg.norm(long_side))


@pytest.mark.parametrize("rod_yaw, hand_yaw, drop_yaw", [
    (0.2, 1.0, 0.5), (0.0, math.pi / 2, 0.0), (1.3, -0.4, 1.9), (-0.7, 0.3, -1.6), (0.1, 0.1, 0.1),
])
def test_drop_misalignment_is_the_turned_rods_angle_to_the_world_x_axis(rod_yaw, hand_yaw, drop_yaw):
    s = make_state(ee=(0.5, 0.12, 0.0115, hand_yaw), rod0=(0.5, 0.12, 0.0115, rod_yaw), width=C.ROD_WIDTH)
    params = np.array([0.43, -0.127, 0.18, drop_yaw])
    want = _misalignment_from_x(rod_yaw + drop_yaw - hand_yaw)  # the rod turns with the hand
    assert drop_misalignment(s, params) == pytest.approx(want, abs=1e-9)
    assert drop_misalignment(s.replace(gripper_width=0.07), params) == math.pi / 2  # nothing in hand


def test_the_drawer_is_open_from_its_threshold_on():
    assert drawer_open(make_state(drawer=(0.4, C.DRAWER_OPEN_Y, 0.045)))
    assert not drawer_open(make_state(drawer=(0.4, C.DRAWER_OPEN_Y + 1e-9, 0.045)))


def _segment_distance(rod, x: float, y: float) -> float:
    """Distance from (x, y) to the rod's centre line."""
    a, b = _centre_line(rod[0], rod[1], rod[3])
    pts = a + np.linspace(0.0, 1.0, 4001)[:, None] * (b - a)
    return float(np.min(np.linalg.norm(pts - np.array([x, y]), axis=1)))


def test_the_rod_a_grasp_takes_is_the_one_whose_centre_line_passes_closest():
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 300:
        r0 = (*rng.uniform([0.3, -0.2], [0.6, 0.2]), 0.0115, rng.uniform(-math.pi, math.pi))
        r1 = (*rng.uniform([0.3, -0.2], [0.6, 0.2]), 0.0115, rng.uniform(-math.pi, math.pi))
        x, y = rng.uniform([0.25, -0.25], [0.65, 0.25])
        d0, d1 = _segment_distance(r0, x, y), _segment_distance(r1, x, y)
        if abs(d0 - d1) < 1e-3:  # too close to call with a sampled segment
            continue
        assert nearest_rod(make_state(rod0=r0, rod1=r1), x, y) == (0 if d0 < d1 else 1), (r0, r1, x, y)
        checked += 1


def test_pick_targets_the_rod_at_the_grasps_x_and_y(box_task):
    # a grasp on rod1, which lies flat, while rod0 leans on a wall where the grasp's x and z (taken
    # for a y) would point: the precondition looks at rod1 and accepts
    s = make_state(rod0=(0.33, 0.0115, 0.05, 0.0), rod1=(0.3, 0.15, 0.0115, 0.0))
    assert precondition(box_task, "pick", s, [0.3, 0.15, 0.0115, math.pi / 2])


def test_pick_at_rod1_refuses_fingers_landing_on_rod0(box_task):
    task = box_task
    s = make_state(rod0=(0.54, 0.10, 0.0115, 0.0), rod1=(0.5, 0.10, 0.0115, 0.0))
    assert not precondition(task, "pick", s, [0.5, 0.10, 0.0115, math.pi / 2])
    far = make_state(rod0=(0.62, 0.10, 0.0115, 0.0), rod1=(0.5, 0.10, 0.0115, 0.0))
    assert precondition(task, "pick", far, [0.5, 0.10, 0.0115, math.pi / 2])


def test_one_drop_asked_for_is_one_drop_given(box_task):
    s = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    assert len(generate(box_task, "lift-and-drop", s, np.random.default_rng(0), n=1)) == 1


@pytest.mark.parametrize("yaw, current, want", [
    (0.3, 0.0, 0.3), (0.3, 2.5, 0.3),
    (1.8, -1.0, 1.8 - math.pi), (1.8, 1.5, 1.8), (-1.8, 1.0, -1.8 + math.pi), (-1.8, -1.5, -1.8),
    (C.HAND_YAW_LIMIT, C.HAND_YAW_LIMIT, C.HAND_YAW_LIMIT), (5.0, 0.0, 5.0 - 2 * math.pi),
])
def test_the_hand_takes_the_nearest_reachable_half_turn(yaw, current, want):
    assert reachable_hand_yaw(yaw, current) == pytest.approx(want, abs=1e-12)


def test_a_yaw_outside_the_wrists_reach_at_every_half_turn_has_no_hand_yaw(monkeypatch):
    monkeypatch.setattr(C, "HAND_YAW_LIMIT", 0.1)
    assert reachable_hand_yaw(1.0, 0.0) is None
    assert reachable_hand_yaw(0.1, 0.0) == pytest.approx(0.1)


def test_termination_tolerances_are_strict_and_the_gripper_widths_inclusive():
    origin = np.array([0.0, 0.0, 0.0, 0.0])
    assert not terminated("pick", origin, np.array([C.EPS_P, 0.0, 0.0]), 0.0, C.ROD_WIDTH)
    assert terminated("pick", origin, np.array([C.EPS_P - 1e-9, 0.0, 0.0]), 0.0, C.ROD_WIDTH)
    assert terminated("pick", origin, np.zeros(3), 0.9 * C.EPS_PSI, C.ROD_WIDTH)
    assert terminated("pick", origin, np.zeros(3), math.pi - 0.9 * C.EPS_PSI, C.ROD_WIDTH)  # a half turn off
    assert not terminated("pick", origin, np.zeros(3), 1.1 * C.EPS_PSI, C.ROD_WIDTH)
    assert terminated("pick", origin, np.zeros(3), 0.0, C.ROD_WIDTH + C.GRIPPER_CLOSED_TOL)
    assert not terminated("pick", origin, np.zeros(3), 0.0, C.ROD_WIDTH + C.GRIPPER_CLOSED_TOL + 1e-9)
    assert not terminated("lift-and-drop", origin, np.zeros(3), 0.0, C.W_OPEN)
    assert terminated("lift-and-drop", origin, np.zeros(3), 0.0, C.W_OPEN + 1e-9)


def test_the_drawer_is_grasped_with_the_hand_parallel_to_its_front(drawer_task):
    s = make_state(drawer=DRAWER_CLOSED, rod0=(0.4, -0.25, 0.0115, 0.0), rod1=(0.3, -0.25, 0.0115, 0.0))
    assert [c[3] for c in generate(drawer_task, "open-drawer", s, np.random.default_rng(2))] == \
        [math.pi / 2] * C.PARAMS_PER_SKILL


def test_pick_offers_each_grasp_at_the_reachable_half_turns_of_the_hand(box_task):
    # rod yaw 0.2708: across it the hand is at -1.3 rad, and a half turn on (1.84) is within the wrist's
    # 2 rad as well; the other half turn (-4.44) is not
    yaw = -1.3 - math.pi / 2 + math.pi
    cands = generate(box_task, "pick", make_state(rod0=(0.5, 0.12, 0.0115, yaw)), np.random.default_rng(0), n=10)
    assert sorted({round(float(c[3]), 9) for c in cands}) == [-1.3, round(-1.3 + math.pi, 9)]
    assert len(cands) == 2 * len(C.GRASP_OFFSETS)
    # across a rod at -0.2708 the hand is at 1.3 rad, and the reachable half turn lies below (-1.84)
    turned = generate(box_task, "pick", make_state(rod0=(0.5, 0.12, 0.0115, 1.3 - math.pi / 2)),
                      np.random.default_rng(0), n=10)
    assert sorted({round(float(c[3]), 9) for c in turned}) == [round(1.3 - math.pi, 9), 1.3]
    # at rod yaw 0 the hand is at -pi/2, and +pi/2 is the other reachable half turn
    flat = generate(box_task, "pick", make_state(rod0=(0.5, 0.12, 0.0115, 0.0)), np.random.default_rng(0), n=10)
    assert sorted({round(float(c[3]), 9) for c in flat}) == [round(-math.pi / 2, 9), round(math.pi / 2, 9)]


@pytest.mark.parametrize("rod_z, grasp_z", [(0.0115, 0.0115), (0.004, C.ROD_HEIGHT / 2), (0.015, 0.015)])
def test_pick_grasps_at_the_rods_height_never_below_its_half_height(box_task, rod_z, grasp_z):
    s = make_state(rod0=(0.5, 0.12, rod_z, 0.3))
    cands = generate(box_task, "pick", s, np.random.default_rng(0), n=10)
    assert cands and all(c[2] == grasp_z for c in cands)


def test_drops_spread_around_the_goal_and_to_both_sides_of_the_yaw_centre(box_task):
    s = make_state(ee=(0.5, 0.12, 0.0115, math.pi / 2), rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    cands = np.array(generate(box_task, "lift-and-drop", s, np.random.default_rng(5), n=200))
    off = cands[:, :2] - np.asarray(box_task.drop_point(s))[:2]
    # every quarter around the goal is used, and the yaw lies on both sides of its centre
    quarters = {(bool(dx > 0), bool(dy > 0)) for dx, dy in off}
    assert len(quarters) == 4
    turn = np.array([fold_half_turn(c[3] - C.DROP_YAW_CENTRE) for c in cands])
    assert turn.min() < -0.05 and turn.max() > 0.05
