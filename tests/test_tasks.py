"""The tasks' start distributions, drop points, goal regions and heuristics, by hand."""

import math

import numpy as np
import pytest
from conftest import make_state

from planner import constants as C
from planner.geometry import box_rect, drawer_sweep_rect, overlap, rod_rect
from planner.tasks import Task, TaskError

CLOSED = (0.40, C.DRAWER_FRONT_Y_CLOSED, 0.045)


@pytest.mark.parametrize("name", C.TASKS)
def test_starts_put_both_rods_flat_in_their_ranges_apart_and_clear_of_the_fixture(name):
    task = Task(name)
    xr, yr = (C.DRAWER_ROD_X, C.DRAWER_ROD_Y) if task.has_drawer else (C.BOX_ROD_X, C.BOX_ROD_Y)
    fixture = drawer_sweep_rect(C.FIXTURE_CLEARANCE) if task.has_drawer else box_rect(C.FIXTURE_CLEARANCE)
    yaws = []
    for seed in range(150):
        start = task.sample_start(np.random.default_rng(seed))
        assert start.ee == (*C.EE_START, 0.0) and start.gripper_width == C.GRIPPER_OPEN_WIDTH
        for x, y, yaw in start.rods:
            assert xr[0] <= x <= xr[1] and yr[0] <= y <= yr[1] and C.ROD_YAW[0] <= yaw <= C.ROD_YAW[1]
            assert not overlap(rod_rect(x, y, yaw), fixture)
            yaws.append(yaw)
        a, b = start.rods
        assert not overlap(rod_rect(*b), rod_rect(*a, margin=C.ROD_CLEARANCE))
    assert task.sample_start(np.random.default_rng(3)) == task.sample_start(np.random.default_rng(3))
    assert task.sample_start(np.random.default_rng(3)) != task.sample_start(np.random.default_rng(4))
    assert max(yaws) > math.pi  # the whole yaw range is drawn from


def test_a_start_range_with_no_room_is_refused(monkeypatch):
    monkeypatch.setattr(C, "BOX_ROD_X", (0.43, 0.43))  # both rods on the same line, inside the box
    monkeypatch.setattr(C, "BOX_ROD_Y", (-0.127, -0.127))
    with pytest.raises(TaskError, match="could not place two rods"):
        Task("rod-in-box").sample_start(np.random.default_rng(0))


def test_drop_points_by_hand():
    assert list(Task("rod-in-box").drop_point(make_state())) == list(C.BOX_CENTER)
    drawer = Task("rod-in-drawer")
    # the middle of what lies in front of the chest, behind the front's 1 cm wall
    opened = drawer.drop_point(make_state(drawer=(0.40, -0.02, 0.045)))
    assert opened == pytest.approx([0.40, (-0.02 + 0.01 + 0.17) / 2])
    # a closed drawer: as if opened to the threshold
    assert drawer.drop_point(make_state(drawer=CLOSED)) == pytest.approx([0.40, (0.08 + 0.01 + 0.17) / 2])


def test_goal_regions_by_hand():
    box, flat = Task("rod-in-box").goal_region(make_state())
    assert (box.cx, box.cy, box.hx, box.hy, box.yaw) == pytest.approx((0.43, -0.127, 0.105, 0.086, 0.0))
    assert flat == pytest.approx(0.006 + 0.0115)
    drawer, flat = Task("rod-in-drawer").goal_region(make_state(drawer=(0.41, -0.02, 0.045)))
    # from 0.5 cm behind the front's centre to 0.5 cm short of the drawer's 38 cm
    assert (drawer.cx, drawer.cy, drawer.hx, drawer.hy) == pytest.approx((0.41, 0.17, 0.115, 0.185))
    assert flat == pytest.approx(C.DRAWER_FLOOR_Z + 0.0115)


def test_the_goal_is_the_target_rods_and_the_drawer_open_from_its_threshold():
    cx, cy = C.BOX_CENTER
    flat = C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2
    in_box = make_state(rod0=(cx, cy, flat, math.pi / 2), rod1=(0.3, 0.15, 0.0115, 0.0))
    assert Task("rod-in-box").is_goal(in_box) and not Task("rod-in-box", target_rod=1).is_goal(in_box)
    swapped = make_state(rod1=(cx, cy, flat, math.pi / 2), rod0=(0.3, 0.15, 0.0115, 0.0))
    assert Task("rod-in-box", target_rod=1).is_goal(swapped)
    drawer = Task("rod-in-drawer")
    rod = (0.40, C.DRAWER_OPEN_Y + 0.19, C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2, 0.0)
    assert drawer.is_goal(make_state(rod0=rod, drawer=(0.40, C.DRAWER_OPEN_Y, 0.045)))
    assert not drawer.is_goal(make_state(rod0=rod, drawer=(0.40, C.DRAWER_OPEN_Y + 1e-9, 0.045)))
    with pytest.raises(TaskError):
        Task("rod-in-box", target_rod=2)


def test_heuristics_by_hand():
    box = Task("rod-in-box")
    cx, cy = C.BOX_CENTER
    assert box.heuristic(make_state(rod0=(cx, cy, C.BOX_HEURISTIC_Z, 0.0))) == pytest.approx(0.0, abs=1e-12)
    assert box.heuristic(make_state(rod0=(cx + 0.03, cy, C.BOX_HEURISTIC_Z + 0.04, 1.0))) == pytest.approx(0.05)
    drawer = Task("rod-in-drawer")
    at_drop = (0.40, 0.13, 0.0115, 0.0)
    assert drawer.heuristic(make_state(rod0=at_drop, drawer=(0.40, 0.08, 0.045))) == pytest.approx(0.0, abs=1e-12)
    # still 3 cm to open, the rod 5 cm off in the plane (its height does not count)
    assert drawer.heuristic(make_state(rod0=(0.43, 0.17, 0.2, 0.0), drawer=CLOSED)) == pytest.approx(0.03 + 0.05)
    assert drawer.heuristic(make_state(rod0=at_drop, drawer=(0.40, -0.02, 0.045))) == pytest.approx(0.05)
