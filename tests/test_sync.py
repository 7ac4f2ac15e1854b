"""Setting a scene to a state and reading it back (the simulator model starts every prediction so)."""

import math

import numpy as np
import pytest
from conftest import make_state

from planner import constants as C
from planner.state import fold_half_turn
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.profile import model_profile
from planner.world.scene import build_scene
from planner.world.sync import read_state, write_state


@pytest.fixture(scope="module")
def drawer_scene():
    scene = build_scene("rod-in-drawer", model_profile("rod-in-drawer"))
    yield scene, Controller(scene, model_profile("rod-in-drawer"))
    p.disconnect(scene.client)


def test_a_free_state_reads_back_as_written(drawer_scene):
    scene, ctl = drawer_scene
    s = make_state(ee=(0.45, 0.05, 0.20, 0.3), rod0=(0.35, -0.25, 0.0115, 0.4), rod1=(0.5, -0.22, 0.0115, -1.2),
                   width=0.07, drawer=(0.40, 0.02, 0.045))
    write_state(scene, ctl, s, held=None)
    back = read_state(scene, ctl)
    assert np.allclose(back.ee[:3], s.ee[:3], atol=2e-3) and abs(fold_half_turn(back.ee[3] - 0.3)) < 0.01
    for i in (0, 1):
        assert np.allclose(back.rod(i)[:3], s.rod(i)[:3], atol=1e-9)
        assert fold_half_turn(back.rod(i)[3] - s.rod(i)[3]) == pytest.approx(0.0, abs=1e-6)
    assert back.drawer[1] == pytest.approx(0.02, abs=1e-5) and back.gripper_width == pytest.approx(0.07, abs=2e-3)


def test_a_held_rod_is_put_across_the_fingers_at_the_hand_keeping_where_along_it_was_held(drawer_scene):
    scene, ctl = drawer_scene
    hand_yaw = 0.3
    axis = np.array([-math.sin(hand_yaw + math.pi / 2), math.cos(hand_yaw + math.pi / 2)])  # the held rod's long side
    across = np.array([axis[1], -axis[0]])
    ee = np.array([0.45, 0.05, 0.06])
    # observed (noisy) 4 cm along from its centre, 6 mm off the fingers' line and 2 cm low, turned 0.2 rad
    rod = (*(ee[:2] - 0.04 * axis + 0.006 * across), 0.04, hand_yaw + math.pi / 2 + 0.2)
    s = make_state(ee=(*ee, hand_yaw), rod0=rod, rod1=(0.5, -0.22, 0.0115, 0.0), width=C.ROD_WIDTH)
    write_state(scene, ctl, s, held=0)
    back = read_state(scene, ctl)
    assert np.allclose(back.rod(0)[:2], ee[:2] - 0.04 * axis, atol=1e-9) and back.rod(0)[2] == pytest.approx(0.06)
    assert fold_half_turn(back.rod(0)[3] - (hand_yaw + math.pi / 2)) == pytest.approx(0.0, abs=1e-6)
    # held beyond its end: the hand grips the end
    far = s.replace(rod0_x=float(ee[0] - 0.2 * axis[0]), rod0_y=float(ee[1] - 0.2 * axis[1]))
    write_state(scene, ctl, far, held=0)
    assert np.allclose(read_state(scene, ctl).rod(0)[:2], ee[:2] - C.ROD_LENGTH / 2 * axis, atol=1e-9)
    other = s.replace(rod0_x=float(ee[0] + 0.2 * axis[0]), rod0_y=float(ee[1] + 0.2 * axis[1]))
    write_state(scene, ctl, other, held=0)
    assert np.allclose(read_state(scene, ctl).rod(0)[:2], ee[:2] + C.ROD_LENGTH / 2 * axis, atol=1e-9)
    for body in scene.rods:  # set at rest
        assert np.allclose(np.array(p.getBaseVelocity(body, physicsClientId=scene.client)), 0.0)


def test_a_hand_or_rod_seen_below_the_floor_is_set_on_it(drawer_scene):
    scene, ctl = drawer_scene
    s = make_state(ee=(0.45, 0.05, 0.004, 0.0), rod0=(0.45, 0.05, 0.0, 0.0), rod1=(0.3, -0.22, -0.003, 0.0),
                   width=C.ROD_WIDTH)
    write_state(scene, ctl, s, held=0)
    back = read_state(scene, ctl)
    assert back.rod(0)[2] == pytest.approx(C.ROD_HEIGHT / 2) and back.rod(1)[2] == pytest.approx(C.ROD_HEIGHT / 2)
    assert back.ee[2] == pytest.approx(C.ROD_HEIGHT / 2, abs=2e-3)


def test_a_gripper_seen_closed_past_a_held_rod_or_open_past_its_reach_is_set_within_them(drawer_scene):
    scene, ctl = drawer_scene
    s = make_state(ee=(0.45, 0.05, 0.06, 0.0), rod0=(0.45, 0.05, 0.06, math.pi / 2), width=0.005)
    write_state(scene, ctl, s, held=0)
    assert read_state(scene, ctl).gripper_width == pytest.approx(C.ROD_WIDTH, abs=1e-3)
    write_state(scene, ctl, s.replace(gripper_width=0.2), held=None)
    assert read_state(scene, ctl).gripper_width == pytest.approx(C.GRIPPER_MAX_WIDTH, abs=1e-3)


def test_a_drawer_seen_past_its_travel_is_set_at_its_end_and_a_box_scene_has_none(drawer_scene):
    scene, ctl = drawer_scene
    for seen, set_to in ((0.15, C.DRAWER_FRONT_Y_CLOSED), (-0.5, C.DRAWER_FRONT_Y_CLOSED - C.DRAWER_TRAVEL)):
        write_state(scene, ctl, make_state(drawer=(0.40, seen, 0.045)), held=None)
        assert read_state(scene, ctl).drawer[1] == pytest.approx(set_to, abs=1e-5)
        assert p.getJointState(scene.chest, 0, physicsClientId=scene.client)[1] == 0.0  # at rest
    box = build_scene("rod-in-box", model_profile("rod-in-box"))
    try:
        assert list(read_state(box, Controller(box, model_profile("rod-in-box"))).drawer) == [0.0, 0.0, 0.0]
    finally:
        p.disconnect(box.client)
