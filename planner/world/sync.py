"""Reading a scene's state and setting a scene to a state: shared by the world and the simulator model."""

from __future__ import annotations

import math

import numpy as np

from planner import constants as C
from planner.state import State
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.scene import Scene, rod_quat, rod_yaw


def read_state(scene: Scene, ctl: Controller) -> State:
    """The scene's true state in the project's layout."""
    cid = scene.client
    pos, yaw = ctl.ee_pose()
    rods = []
    for body in scene.rods:
        rp, rq = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        rods.append([*rp, rod_yaw(rq)])
    drawer = (0.0, 0.0, 0.0)
    if scene.chest is not None:
        drawer = p.getLinkState(scene.chest, 0, computeForwardKinematics=1, physicsClientId=cid)[4]
    return State.from_parts([*pos, yaw], rods[0], rods[1], ctl.gripper_width(), drawer)


def place_rod(scene: Scene, i: int, x: float, y: float, z: float, yaw: float) -> None:
    p.resetBasePositionAndOrientation(scene.rods[i], [x, y, z], rod_quat(yaw), physicsClientId=scene.client)
    p.resetBaseVelocity(scene.rods[i], [0, 0, 0], [0, 0, 0], physicsClientId=scene.client)


def set_drawer(scene: Scene, front_y: float) -> None:
    q = float(np.clip(C.DRAWER_FRONT_Y_CLOSED - front_y, 0.0, C.DRAWER_TRAVEL))
    p.resetJointState(scene.chest, 0, q, 0.0, physicsClientId=scene.client)


def write_state(scene: Scene, ctl: Controller, state: State, held: int | None) -> None:
    """Set the scene to a state. The state holds no joint angles, so the arm comes from IK
    with an upright elbow; a held rod is put between the fingers, across them, at the hand's
    height, so the grasp is physically consistent despite perception noise."""
    ee = state.ee.copy()
    # perception noise can put the observed hand below a rod's centre height, i.e. its fingertips in
    # the floor; the simulator would start from an interpenetration and squeeze the rod out
    ee[2] = max(float(ee[2]), C.ROD_HEIGHT / 2)
    width = float(np.clip(state.gripper_width, 0.0, C.GRIPPER_MAX_WIDTH))
    if held is not None:
        width = max(width, C.ROD_WIDTH)
    ctl.reset_arm(ee[:3], float(ee[3]), width)
    for i in (0, 1):
        x, y, z, yaw = state.rod(i)
        if i == held:
            yaw = ee[3] + math.pi / 2  # the long axis across the closing direction
            axis = np.array([-math.sin(yaw), math.cos(yaw)])
            along = float(np.clip((state.rod(i)[:2] - ee[:2]) @ axis, -C.ROD_LENGTH / 2, C.ROD_LENGTH / 2))
            x, y = ee[:2] + along * axis
            z = ee[2]
        place_rod(scene, i, float(x), float(y), max(float(z), C.ROD_HEIGHT / 2), float(yaw))
    if scene.chest is not None:
        set_drawer(scene, float(state.drawer[1]))
