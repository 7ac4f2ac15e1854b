"""Success is judged on the world's true poses: a rod leaning on the box rim or lying across the
chest edge is never in the goal; one lying inside is. Rods are placed by hand and left to settle."""

import math

import numpy as np
import pytest
from conftest import rotation

from planner import constants as C
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.sync import set_drawer
from planner.world.world import PybulletWorld


@pytest.fixture(scope="module")
def world():
    w = PybulletWorld(record=False)
    yield w
    w.close()


def _place(world, x, y, z, yaw, pitch=0.0, settle_s=1.0):
    sc = world.scene
    q = p.getQuaternionFromEuler([pitch, 0.0, yaw])  # pitch about the rod's short axis tilts its long axis
    p.resetBasePositionAndOrientation(sc.rods[0], [x, y, z], q, physicsClientId=sc.client)
    p.resetBaseVelocity(sc.rods[0], [0, 0, 0], [0, 0, 0], physicsClientId=sc.client)
    world.ctl.step(round(settle_s / world.profile.time_step))
    return world.true_state().rod(0)


def test_box_rod_lying_inside_is_in_the_goal(world):
    task = Task("rod-in-box")
    world.reset(task, 0)
    rod = _place(world, *C.BOX_CENTER, C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2 + 0.002, math.pi / 2)
    assert rod[2] < 0.03
    assert world.goal_reached() and task.is_goal(world.true_state())


def test_box_rod_leaning_on_the_rim_is_not_in_the_goal(world):
    task = Task("rod-in-box")
    world.reset(task, 0)
    # along x, one end on the +x wall's top (z 0.116), the other on the box floor
    cx, cy = C.BOX_CENTER
    tilt = math.asin((C.BOX_DEPTH - C.BOX_FLOOR_THICK) / C.ROD_LENGTH) * 0.95
    x = cx + C.BOX_INNER[0] / 2 + C.BOX_WALL / 2 - C.ROD_LENGTH / 2 * math.cos(tilt)
    rod = _place(world, x, cy, C.BOX_FLOOR_THICK + C.ROD_LENGTH / 2 * math.sin(tilt) + 0.015, math.pi / 2, pitch=tilt)
    assert 0.05 < rod[2] < 0.1, f"the rod did not stay leaning (z {rod[2]:.3f})"
    assert not world.goal_reached()
    assert not task.is_goal(world.true_state())  # the planner's test agrees on the true 4-D state


def test_drawer_rod_across_the_chest_edge_is_not_in_the_goal(world):
    task = Task("rod-in-drawer")
    world.reset(task, 0)
    set_drawer(world.scene, -0.02)
    world.ctl.step(50)
    # along y, its far end on the chest's top panel, its near end on the drawer bottom
    tilt = math.asin((C.CHEST_HEIGHT - C.DRAWER_FLOOR_Z) / C.ROD_LENGTH)
    y = C.CHEST_FRONT_Y + 0.03 - C.ROD_LENGTH / 2 * math.cos(tilt)
    rod = _place(world, C.CHEST_CENTER_X, y, C.DRAWER_FLOOR_Z + C.ROD_LENGTH / 2 * math.sin(tilt) + 0.02, 0.0,
                 pitch=tilt)
    state = world.true_state()
    assert state.drawer[1] <= C.DRAWER_OPEN_Y
    assert rod[2] > 0.05, f"the rod did not stay across the edge (z {rod[2]:.3f})"
    assert not world.goal_reached() and not task.is_goal(state)


def test_drawer_rod_lying_inside_the_open_drawer_is_in_the_goal(world):
    task = Task("rod-in-drawer")
    world.reset(task, 0)
    set_drawer(world.scene, -0.02)
    world.ctl.step(50)
    front = world.true_state().drawer
    rod = _place(world, front[0], front[1] + 0.09, C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2 + 0.002, math.pi / 2)
    assert rod[2] < 0.04
    assert world.goal_reached() and task.is_goal(world.true_state())
    set_drawer(world.scene, C.DRAWER_FRONT_Y_CLOSED)  # pushed shut with the rod inside: not open, not a success
    world.ctl.step(50)
    assert not world.goal_reached()


# --- the judge on poses set by hand, not settled: where its volume ends -----------------------------
TOL = C.FLAT_CORNER_TOL
MM = 0.001


def _put(world, x, y, z, yaw, pitch=0.0):
    sc = world.scene
    q = p.getQuaternionFromEuler([pitch, 0.0, yaw])
    p.resetBasePositionAndOrientation(sc.rods[0], [x, y, z], q, physicsClientId=sc.client)


# a rod along the box's x: its centre may be 21/2 - 18.5/2 = 1.25 cm off-centre in x, 8.6 - 1.15 = 7.45 cm in y
BOX_X, BOX_Y = C.BOX_INNER[0] / 2 - C.ROD_LENGTH / 2, C.BOX_INNER[1] / 2 - C.ROD_WIDTH / 2
BOX_CASES = [  # (x, y, z offset, pitch) in the box's frame, in the goal?
    ((0, 0, 0, 0), True),
    ((BOX_X - MM, 0, 0, 0), True), ((BOX_X + MM, 0, 0, 0), False),
    ((-BOX_X + MM, 0, 0, 0), True), ((-BOX_X - MM, 0, 0, 0), False),
    ((0, BOX_Y - MM, 0, 0), True), ((0, BOX_Y + MM, 0, 0), False),
    ((0, -BOX_Y + MM, 0, 0), True), ((0, -BOX_Y - MM, 0, 0), False),
    ((0, 0, TOL - MM, 0), True), ((0, 0, TOL + MM, 0), False),  # hovering above the floor
    ((0, 0, -TOL + MM, 0), True), ((0, 0, -TOL - MM, 0), False),  # sunk into it
    ((0, 0, 0, 0.005), True), ((0, 0, 0, 0.3), False),  # tilted: one end 2.7 cm up
]


@pytest.mark.parametrize("box_pose", [(*C.BOX_CENTER, 0.0), (0.46, -0.05, 0.5)], ids=["as-built", "pushed-and-turned"])
@pytest.mark.parametrize("case, inside", BOX_CASES)
def test_the_box_judge_takes_a_rod_whose_corners_are_all_within_the_inner_walls_and_flat(world, box_pose, case,
                                                                                           inside):
    from planner.world.scene import BOX_COM_Z

    task = Task("rod-in-box")
    world.reset(task, 0)
    bx, by, turn = box_pose
    sc = world.scene
    p.resetBasePositionAndOrientation(sc.box, [bx, by, BOX_COM_Z], p.getQuaternionFromEuler([0, 0, turn]),
                                      physicsClientId=sc.client)  # the centre of mass sits above the frame
    lx, ly, dz, pitch = case
    x, y = np.array([bx, by]) + rotation(turn) @ [lx, ly]
    _put(world, x, y, C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2 + dz, turn + math.pi / 2, pitch)
    assert world.goal_reached() is inside


# a rod along the drawer's y: 0.5 cm of front panel, 38 cm of drawer, 11.5 cm either side of its middle
DRAWER_NEAR = C.DRAWER_WALL / 2 + C.ROD_LENGTH / 2
DRAWER_FAR = C.DRAWER_LENGTH - C.DRAWER_WALL / 2 - C.ROD_LENGTH / 2
DRAWER_X = C.DRAWER_INNER_X / 2 - C.ROD_WIDTH / 2
DRAWER_CASES = [  # (x, y behind the front's centre, z offset) with the front at y, in the goal?
    ((0, 0.19, 0), -0.02, True),
    ((0, DRAWER_NEAR + MM, 0), -0.02, True), ((0, DRAWER_NEAR - MM, 0), -0.02, False),
    ((0, DRAWER_FAR - MM, 0), -0.02, True), ((0, DRAWER_FAR + MM, 0), -0.02, False),
    ((DRAWER_X - MM, 0.19, 0), -0.02, True), ((DRAWER_X + MM, 0.19, 0), -0.02, False),
    ((-DRAWER_X + MM, 0.19, 0), -0.02, True), ((-DRAWER_X - MM, 0.19, 0), -0.02, False),
    ((0, 0.19, TOL - MM), -0.02, True), ((0, 0.19, TOL + MM), -0.02, False),
    ((0, 0.19, 0), C.DRAWER_OPEN_Y - MM, True), ((0, 0.19, 0), C.DRAWER_OPEN_Y + MM, False),  # open enough?
]


@pytest.mark.parametrize("case, front_y, inside", DRAWER_CASES)
def test_the_drawer_judge_takes_a_rod_within_the_open_drawers_walls_and_flat(world, case, front_y, inside):
    task = Task("rod-in-drawer")
    world.reset(task, 0)
    set_drawer(world.scene, front_y)
    fx, fy, _ = world.true_state().drawer
    assert fy == pytest.approx(front_y, abs=1e-5)
    lx, ly, dz = case
    _put(world, fx + lx, fy + ly, C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2 + dz, 0.0)
    assert world.goal_reached() is inside
