"""The judge of success on the world's true poses: the target rod rests inside the box or the open
drawer, all eight corners within the inner walls, lying flat on the floor there.

The planner's goal test (`Task.rod_in_goal`) is the same condition on the 4-D state it has; this one
sees what the state cannot: the rod's tilt and the box's true pose after a push.
"""

from __future__ import annotations

import itertools

import numpy as np

from planner import constants as C
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.scene import Scene, base_link_pose


def _local(points: np.ndarray, frame_pos, frame_q) -> np.ndarray:
    """World points (N, 3) in a frame given by its world pose."""
    r = np.array(p.getMatrixFromQuaternion(frame_q)).reshape(3, 3)
    return (points - np.asarray(frame_pos)) @ r


def rod_corners(scene: Scene, rod: int) -> np.ndarray:
    """The eight corners (8, 3) of a rod in the world."""
    pos, q = p.getBasePositionAndOrientation(scene.rods[rod], physicsClientId=scene.client)
    r = np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3)
    half = np.array(C.ROD_HALF_EXTENTS)
    signs = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=np.float64)
    return np.asarray(pos) + (signs * half) @ r.T


def _in_volume(c: np.ndarray, x: tuple[float, float], y: tuple[float, float], floor: float) -> bool:
    return bool(np.all((c[:, 0] >= x[0]) & (c[:, 0] <= x[1]) & (c[:, 1] >= y[0]) & (c[:, 1] <= y[1])
                       & (c[:, 2] >= floor - C.FLAT_CORNER_TOL)
                       & (c[:, 2] <= floor + C.ROD_HEIGHT + C.FLAT_CORNER_TOL)))


def rod_in_goal_true(scene: Scene, task: Task) -> bool:
    corners = rod_corners(scene, task.target_rod)
    cid = scene.client
    if scene.box is not None:
        c = _local(corners, *base_link_pose(cid, scene.box))
        ix, iy = C.BOX_INNER[0] / 2, C.BOX_INNER[1] / 2
        return _in_volume(c, (-ix, ix), (-iy, iy), C.BOX_FLOOR_THICK)
    assert scene.chest is not None
    ls = p.getLinkState(scene.chest, 0, computeForwardKinematics=1, physicsClientId=cid)
    front_pos, front_q = ls[4], ls[5]
    if front_pos[1] > C.DRAWER_OPEN_Y:
        return False
    c = _local(corners, front_pos, front_q)
    fz = C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT / 2  # the drawer frame sits at the front's centre
    hx = C.DRAWER_INNER_X / 2
    return _in_volume(c, (-hx, hx), (C.DRAWER_WALL / 2, C.DRAWER_LENGTH - C.DRAWER_WALL / 2),
                      C.DRAWER_FLOOR_Z - fz)
