"""The pybullet scene measured with rays (and with small probes where rays miss parts of the drawer's
compound shape that collisions find): its box, chest, drawer and rods have the faces that
planner.constants gives them, the sizes every judge (planner.deviation.supports, the goal tests) and
the analytical models take for the real fixtures; the Panda is the URDF's."""

from __future__ import annotations

import numpy as np
import pytest

from planner import constants as C
from planner.world.bullet import p
from planner.world.profile import model_profile
from planner.world.scene import build_scene, drawer_front_closed

FAR = 0.5  # rays start this far from what they measure


def _scene(task: str):
    s = build_scene(task, model_profile(task))
    yield s
    p.disconnect(physicsClientId=s.client)


@pytest.fixture(scope="module")
def box_scene():
    yield from _scene("rod-in-box")


@pytest.fixture(scope="module")
def drawer_scene():
    yield from _scene("rod-in-drawer")


def hit(scene, start, end) -> tuple[int, np.ndarray] | None:
    """The body and point where the ray from `start` to `end` first meets a surface."""
    body, _, _, point, _ = p.rayTest(start, end, physicsClientId=scene.client)[0]
    return None if body < 0 else (body, np.array(point))


def solid(scene, point) -> bool:
    """Whether a 1 mm ball at `point` touches the drawer (the chest's moving link)."""
    ball = p.createMultiBody(0, p.createCollisionShape(p.GEOM_SPHERE, radius=0.001, physicsClientId=scene.client),
                             -1, point, physicsClientId=scene.client)
    try:
        return bool(p.getClosestPoints(scene.chest, ball, 0.0, linkIndexA=0, physicsClientId=scene.client))
    finally:
        p.removeBody(ball, physicsClientId=scene.client)


def down(scene, x, y):
    return hit(scene, (x, y, FAR), (x, y, -0.01))


def along(scene, start, axis: int, sign: float):
    end = list(start)
    end[axis] += sign * FAR
    return hit(scene, start, end)


def test_the_rods_are_as_wide_long_and_high_as_the_real_ones(box_scene):
    scene = box_scene
    rod = scene.rods[0]
    p.resetBasePositionAndOrientation(rod, (0.5, -0.6, C.ROD_HEIGHT / 2), (0, 0, 0, 1), physicsClientId=scene.client)
    body, top = down(scene, 0.5, -0.6)
    assert body == rod and top[2] == pytest.approx(C.ROD_HEIGHT, abs=1e-6)
    z = C.ROD_HEIGHT / 2
    assert along(scene, (0.5 - FAR / 2, -0.6, z), 0, 1)[1][0] == pytest.approx(0.5 - C.ROD_WIDTH / 2, abs=1e-6)
    assert along(scene, (0.5, -0.6 - FAR / 2, z), 1, 1)[1][1] == pytest.approx(-0.6 - C.ROD_LENGTH / 2, abs=1e-6)


def test_the_box_has_its_inner_size_depth_walls_and_floor(box_scene):
    scene = box_scene
    cx, cy = C.BOX_CENTER
    ix, iy, t = C.BOX_INNER[0] / 2, C.BOX_INNER[1] / 2, C.BOX_WALL
    body, floor = down(scene, cx, cy)
    assert body == scene.box and floor[2] == pytest.approx(C.BOX_FLOOR_THICK, abs=1e-6)
    for x, y in ((cx + ix + t / 2, cy), (cx - ix - t / 2, cy), (cx, cy + iy + t / 2), (cx, cy - iy - t / 2),
                 (cx + ix + t / 2, cy + iy + t / 2), (cx - ix - t / 2, cy - iy - t / 2)):  # each wall, two corners
        assert down(scene, x, y)[1][2] == pytest.approx(C.BOX_DEPTH, abs=1e-6)
    for x, y in ((cx, cy - iy - t - 1e-3), (cx + ix + t + 1e-3, cy)):  # just outside: the floor
        assert down(scene, x, y)[0] != scene.box
    inside = (cx, cy, C.BOX_DEPTH / 2)
    assert along(scene, inside, 0, 1)[1][0] == pytest.approx(cx + ix, abs=1e-6)
    assert along(scene, inside, 0, -1)[1][0] == pytest.approx(cx - ix, abs=1e-6)
    assert along(scene, inside, 1, 1)[1][1] == pytest.approx(cy + iy, abs=1e-6)
    assert along(scene, inside, 1, -1)[1][1] == pytest.approx(cy - iy, abs=1e-6)
    outside = (cx + ix + t + FAR / 2, cy, C.BOX_DEPTH / 2)
    assert along(scene, outside, 0, -1)[1][0] == pytest.approx(cx + ix + t, abs=1e-6)  # walls BOX_WALL thick
    outside = (cx, cy - iy - t - FAR / 2, C.BOX_DEPTH / 2)
    assert along(scene, outside, 1, 1)[1][1] == pytest.approx(cy - iy - t, abs=1e-6)


def test_the_chest_and_its_closed_drawer_have_their_floor_sides_front_and_top(drawer_scene):
    scene = drawer_scene
    fx, fy, fz = drawer_front_closed()
    t, hx = C.DRAWER_WALL, C.DRAWER_INNER_X / 2
    y_in = fy + t / 2 + 0.03  # inside the drawer, in front of the chest's opening
    assert y_in < C.CHEST_FRONT_Y
    body, floor = down(scene, fx, y_in)
    assert body == scene.chest and floor[2] == pytest.approx(C.DRAWER_FLOOR_Z, abs=1e-6)
    inside = (fx, y_in, C.DRAWER_FLOOR_Z + C.DRAWER_SIDE_HEIGHT / 2)
    assert along(scene, inside, 0, 1)[1][0] == pytest.approx(fx + hx, abs=1e-6)
    assert along(scene, inside, 0, -1)[1][0] == pytest.approx(fx - hx, abs=1e-6)
    assert along(scene, inside, 1, -1)[1][1] == pytest.approx(fy + t / 2, abs=1e-6)  # the front's inner face
    assert down(scene, fx + hx + t / 2, y_in)[1][2] == pytest.approx(C.DRAWER_FLOOR_Z + C.DRAWER_SIDE_HEIGHT, abs=1e-6)
    front = along(scene, (fx, fy - FAR / 2, fz), 1, 1)[1]
    assert front[1] == pytest.approx(fy - t / 2, abs=1e-6)
    assert down(scene, fx, fy)[1][2] == pytest.approx(C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT, abs=1e-6)
    # the front and the bottom as wide as the drawer with its sides, the bottom resting on DRAWER_BOTTOM_Z
    edge_x = fx + hx + t / 2
    assert along(scene, (edge_x, fy - FAR / 2, fz), 1, 1)[1][1] == pytest.approx(fy - t / 2, abs=1e-6)
    assert hit(scene, (edge_x, y_in, 0.001), (edge_x, y_in, FAR))[1][2] == pytest.approx(C.DRAWER_BOTTOM_Z, abs=1e-6)
    # the sides run the drawer's length to the back, which closes it (probed: rays miss parts of this
    # compound shape inside the chest that collisions find)
    y_back = fy + C.DRAWER_LENGTH - t / 2  # the back's inner face
    assert along(scene, inside, 1, 1)[1][1] == pytest.approx(y_back, abs=1e-6)
    mid, low, high = (C.DRAWER_FLOOR_Z + dz for dz in (C.DRAWER_SIDE_HEIGHT / 2, 0.003, C.DRAWER_SIDE_HEIGHT - 0.003))
    for side in (1, -1):
        assert solid(scene, (fx + side * (hx + t / 2), y_back - 0.005, mid))
        assert solid(scene, (fx + side * (hx + t / 2), y_in, high)) and solid(scene, (fx + side * (hx + t / 2), y_in, low))
        assert not solid(scene, (fx + side * (hx + t / 2), y_in, C.DRAWER_FLOOR_Z + C.DRAWER_SIDE_HEIGHT + 0.003))
        assert not solid(scene, (fx + side * (hx - 0.003), y_back - 0.005, mid))
        assert not solid(scene, (fx + side * (hx + t / 2), y_back + t + 0.003, mid))  # no longer than the drawer
    for z in (low, mid, high):
        assert solid(scene, (fx, y_back + t / 2, z)) and solid(scene, (fx + hx - 0.003, y_back + t / 2, z))
        assert not solid(scene, (fx, y_back - 0.003, z)) and not solid(scene, (fx, y_back + t + 0.003, z))
    assert not solid(scene, (fx, y_back + t / 2, C.DRAWER_FLOOR_Z + C.DRAWER_SIDE_HEIGHT + 0.003))
    body, top = down(scene, C.CHEST_CENTER_X, C.CHEST_FRONT_Y + C.CHEST_DEPTH / 2)
    assert body == scene.chest and top[2] == pytest.approx(C.CHEST_HEIGHT, abs=1e-6)
    edge = along(scene, (C.CHEST_CENTER_X, fy, C.CHEST_HEIGHT - C.CHEST_WALL / 2), 1, 1)[1]
    assert edge[1] == pytest.approx(C.CHEST_FRONT_Y, abs=1e-6)  # the top panel starts at the opening


def test_the_drawer_slides_out_along_minus_y_by_its_travel(drawer_scene):
    scene = drawer_scene
    fx, fy, fz = drawer_front_closed()
    p.resetJointState(scene.chest, 0, C.DRAWER_TRAVEL, 0.0, physicsClientId=scene.client)
    try:
        front = along(scene, (fx, fy - C.DRAWER_TRAVEL - FAR / 2, fz), 1, 1)[1]
        assert front[1] == pytest.approx(fy - C.DRAWER_TRAVEL - C.DRAWER_WALL / 2, abs=1e-6)
        pos = p.getLinkState(scene.chest, 0, computeForwardKinematics=1, physicsClientId=scene.client)[4]
        np.testing.assert_allclose(pos, (fx, fy - C.DRAWER_TRAVEL, fz), atol=1e-9)
        # driven hard either way, the joint stops at its ends: closed, and out by its travel
        for velocity, end in ((0.5, C.DRAWER_TRAVEL), (-0.5, 0.0)):
            p.setJointMotorControl2(scene.chest, 0, p.VELOCITY_CONTROL, targetVelocity=velocity, force=200,
                                    physicsClientId=scene.client)
            for _ in range(round(1.0 / model_profile("rod-in-drawer").time_step)):
                p.stepSimulation(physicsClientId=scene.client)
            assert p.getJointState(scene.chest, 0, physicsClientId=scene.client)[0] == pytest.approx(end, abs=1e-4)
    finally:
        p.setJointMotorControl2(scene.chest, 0, p.VELOCITY_CONTROL, targetVelocity=0,
                                force=model_profile("rod-in-drawer").drawer_joint_friction, physicsClientId=scene.client)
        p.resetJointState(scene.chest, 0, 0.0, 0.0, physicsClientId=scene.client)


def test_the_pandas_joints_links_and_limits_are_the_urdfs(box_scene):
    """The joint indices, names, limits and link frames the controller and the recordings use are those
    of the Panda model pybullet loads."""
    from planner.world.scene import (
        ARM_JOINTS, ARM_LOWER, ARM_MAX_VELOCITY, ARM_UPPER, EE_LINK, FINGER_JOINTS, JOINT_NAMES, LINK_FRAMES,
    )

    def joint(j):
        return p.getJointInfo(box_scene.panda, j, physicsClientId=box_scene.client)

    assert [joint(j)[1].decode() for j in ARM_JOINTS + FINGER_JOINTS] == list(JOINT_NAMES)
    assert [joint(j)[2] for j in ARM_JOINTS] == [p.JOINT_REVOLUTE] * 7
    assert [joint(j)[2] for j in FINGER_JOINTS] == [p.JOINT_PRISMATIC] * 2
    assert tuple(joint(j)[8] for j in ARM_JOINTS) == ARM_LOWER and tuple(joint(j)[9] for j in ARM_JOINTS) == ARM_UPPER
    assert all(ARM_MAX_VELOCITY <= joint(j)[11] for j in ARM_JOINTS)  # within every joint's rated speed
    assert joint(EE_LINK)[12].decode() == "panda_grasptarget"
    for name, link in LINK_FRAMES.items():
        if link >= 0 and name != "ee":
            assert joint(link)[12].decode() == name
    assert LINK_FRAMES["panda_link0"] == -1 and LINK_FRAMES["ee"] == EE_LINK


def test_the_chest_has_its_sides_back_and_top_panel_around_the_drawer(drawer_scene):
    scene = drawer_scene
    cx, t = C.CHEST_CENTER_X, C.CHEST_WALL
    back = C.CHEST_FRONT_Y + C.CHEST_DEPTH
    behind_drawer = (cx, (C.DRAWER_FRONT_Y_CLOSED + C.DRAWER_LENGTH + back) / 2, C.CHEST_HEIGHT / 2)
    assert behind_drawer[1] > C.DRAWER_FRONT_Y_CLOSED + C.DRAWER_LENGTH + C.DRAWER_WALL / 2  # past the drawer's back
    # the sides leave CHEST_CLEARANCE either side of the drawer, and are CHEST_WALL thick
    assert C.CHEST_INNER_HALF_X == pytest.approx(C.DRAWER_INNER_X / 2 + C.DRAWER_WALL + C.CHEST_CLEARANCE)
    assert along(scene, behind_drawer, 0, 1)[1][0] == pytest.approx(cx + C.CHEST_INNER_HALF_X, abs=1e-6)
    assert along(scene, behind_drawer, 0, -1)[1][0] == pytest.approx(cx - C.CHEST_INNER_HALF_X, abs=1e-6)
    outside = (cx + C.CHEST_INNER_HALF_X + t + FAR / 2, behind_drawer[1], C.CHEST_HEIGHT / 2)
    assert along(scene, outside, 0, -1)[1][0] == pytest.approx(cx + C.CHEST_INNER_HALF_X + t, abs=1e-6)
    outside = (cx - C.CHEST_INNER_HALF_X - t - FAR / 2, behind_drawer[1], C.CHEST_HEIGHT / 2)
    assert along(scene, outside, 0, 1)[1][0] == pytest.approx(cx - C.CHEST_INNER_HALF_X - t, abs=1e-6)
    # the back closes the chest CHEST_DEPTH behind the opening; the top panel is CHEST_WALL thick
    assert along(scene, behind_drawer, 1, 1)[1][1] == pytest.approx(back - t, abs=1e-6)
    assert along(scene, (cx, back + FAR / 2, C.CHEST_HEIGHT / 2), 1, -1)[1][1] == pytest.approx(back, abs=1e-6)
    assert along(scene, behind_drawer, 2, 1)[1][2] == pytest.approx(C.CHEST_HEIGHT - t, abs=1e-6)
    # the sides from the floor to the top, from the opening to the back (below and above the drawer)
    assert C.DRAWER_BOTTOM_Z > 0.003 and C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT < C.CHEST_HEIGHT - t - 0.003
    for y in (C.CHEST_FRONT_Y + 0.003, back - t - 0.003):
        for z in (0.003, C.CHEST_HEIGHT - t - 0.003):
            start = (cx, y, z)
            assert along(scene, start, 0, 1)[1][0] == pytest.approx(cx + C.CHEST_INNER_HALF_X, abs=1e-6), (y, z)
            assert along(scene, start, 0, -1)[1][0] == pytest.approx(cx - C.CHEST_INNER_HALF_X, abs=1e-6), (y, z)
    for y in (C.CHEST_FRONT_Y - 0.003, back + 0.003):  # and no further
        for x, sign in ((cx + C.CHEST_INNER_HALF_X + t + FAR / 2, -1), (cx - C.CHEST_INNER_HALF_X - t - FAR / 2, 1)):
            assert along(scene, (x, y, C.CHEST_HEIGHT - t - 0.003), 0, sign) is None, y
    assert down(scene, cx, back - t / 2)[1][2] == pytest.approx(C.CHEST_HEIGHT, abs=1e-6)  # the back under the top
    # the back across the whole width and height; the top panel over the whole width
    for x in (cx - C.CHEST_INNER_HALF_X + 0.003, cx + C.CHEST_INNER_HALF_X - 0.003):
        for z in (0.003, C.CHEST_HEIGHT - t - 0.003):
            assert along(scene, (x, behind_drawer[1], z), 1, 1)[1][1] == pytest.approx(back - t, abs=1e-6)
        assert along(scene, (x, behind_drawer[1], C.CHEST_HEIGHT / 2), 2, 1)[1][2] == pytest.approx(
            C.CHEST_HEIGHT - t, abs=1e-6)
    for x in (cx - C.CHEST_INNER_HALF_X - t / 2, cx + C.CHEST_INNER_HALF_X + t / 2):  # the top over the sides
        assert down(scene, x, behind_drawer[1])[1][2] == pytest.approx(C.CHEST_HEIGHT, abs=1e-6)
    beside = down(scene, cx + C.CHEST_INNER_HALF_X + t + 1e-3, behind_drawer[1])  # no wider: the floor
    assert beside[0] != scene.chest and beside[1][2] == pytest.approx(0.0, abs=1e-9)
