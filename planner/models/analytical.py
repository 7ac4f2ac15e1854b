"""The analytical models of appendix §7.2.2, vectorised over a batch of (state, parameters).

analytical-pick-place: with no rod near the gripper the hand goes to the commanded pose and nothing
else moves; otherwise the nearest rod keeps its gripper-to-rod transform through the move and then
drops: to the floor (z = h/2), onto the drawer bottom when over the drawer, onto the chest top when
over the chest.

analytical-drawer: the fingers' contact with the drawer front is decided from geometry; in contact
the drawer moves by the commanded pull (no joint limits), otherwise it stays. Pick and LiftAndDrop
are free-space moves of the hand for this model.
"""

from __future__ import annotations

import numpy as np

from planner import constants as C
from planner.geometry import FINGER_FOOTPRINT
from planner.state import DRAWER, EE, GRIPPER, ROD0, ROD1, fold_half_turn, wrap_angle
from planner.tasks import Task

CONTACT_MARGIN = 0.02  # a finger this close behind the front counts as touching it
FINGER_HALF = FINGER_FOOTPRINT[0] / 2  # half a finger pad, along the closing direction
FINGER_HALF_SIDE = FINGER_FOOTPRINT[1] / 2  # and across it


def _goal_pose(skill: str, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Commanded final hand positions (N, 3) and yaws (N,)."""
    if skill == "open-drawer":
        return np.stack([params[:, 0], params[:, 4], params[:, 2]], axis=1), params[:, 3]
    return params[:, :3].copy(), params[:, 3]


def _width_after(skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Gripper width after the skill: closed on a rod (Pick), open (LiftAndDrop), unchanged (OpenDrawer)."""
    if skill == "pick":
        return np.full(len(states), C.ROD_WIDTH)
    if skill == "lift-and-drop":
        return np.full(len(states), C.GRIPPER_OPEN_WIDTH)
    return states[:, GRIPPER].copy()


class _Analytical:
    name = "analytical"

    def __init__(self, task: Task) -> None:
        self.task = task

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The hand moves to the commanded pose; then the model's own effect on the objects."""
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        out = states.copy()
        pos, yaw = _goal_pose(skill, params)
        out[:, 0:3] = pos
        out[:, 3] = wrap_angle(yaw)
        out[:, GRIPPER] = _width_after(skill, states, params)
        self._objects(skill, states, params, out)
        return out

    def _objects(self, skill: str, states: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
        """Move objects in `out` (in place); free space: nothing moves."""


class AnalyticalPickPlace(_Analytical):
    name = "analytical-pick-place"

    def _objects(self, skill: str, states: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
        ee = states[:, EE]
        rods = np.stack([states[:, ROD0], states[:, ROD1]], axis=1)  # (N, 2, 4)
        dist = np.linalg.norm(rods[:, :, :3] - ee[:, None, :3], axis=2)
        nearest = np.argmin(dist, axis=1)
        attached = dist[np.arange(len(states)), nearest] < C.ROD_LENGTH / 2
        if not attached.any():
            return
        idx = np.nonzero(attached)[0]
        rod = rods[idx, nearest[idx]]
        goal_pos, goal_yaw = _goal_pose(skill, params[idx])
        dyaw = goal_yaw - ee[idx, 3]
        c, s = np.cos(dyaw), np.sin(dyaw)
        r = rod[:, :2] - ee[idx, :2]
        new_xy = goal_pos[:, :2] + np.stack([c * r[:, 0] - s * r[:, 1], s * r[:, 0] + c * r[:, 1]], axis=1)
        new_z = self._drop_height(new_xy, states[idx])
        new_yaw = fold_half_turn(rod[:, 3] + dyaw)
        for k, n in enumerate(idx):
            sl = ROD0 if nearest[n] == 0 else ROD1
            out[n, sl] = [new_xy[k, 0], new_xy[k, 1], new_z[k], new_yaw[k]]

    def _drop_height(self, xy: np.ndarray, states: np.ndarray) -> np.ndarray:
        z = np.full(len(xy), C.ROD_HEIGHT / 2)
        if not self.task.has_drawer:
            return z
        fx, fy = states[:, DRAWER][:, 0], states[:, DRAWER][:, 1]
        in_x = np.abs(xy[:, 0] - fx) <= C.DRAWER_INNER_X / 2 + C.DRAWER_WALL
        over_chest = (np.abs(xy[:, 0] - C.CHEST_CENTER_X) <= C.DRAWER_INNER_X / 2 + C.DRAWER_WALL + 0.015) & (
            xy[:, 1] >= C.CHEST_FRONT_Y) & (xy[:, 1] <= C.CHEST_FRONT_Y + C.CHEST_DEPTH)
        over_drawer = in_x & (xy[:, 1] >= fy) & (xy[:, 1] <= fy + C.DRAWER_LENGTH)
        z = np.where(over_drawer, C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2, z)
        return np.where(over_chest, C.CHEST_HEIGHT + C.ROD_HEIGHT / 2, z)


class AnalyticalDrawer(_Analytical):
    name = "analytical-drawer"

    def _objects(self, skill: str, states: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
        if skill != "open-drawer" or not self.task.has_drawer:
            return  # free space for Pick and LiftAndDrop
        contact = self.in_contact(states, params)
        pull = params[:, 4] - params[:, 1]  # negative: the drawer opens along -y
        out[:, DRAWER.start + 1] = np.where(contact, states[:, DRAWER.start + 1] + pull, states[:, DRAWER.start + 1])

    @staticmethod
    def in_contact(states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Whether a finger at the start pose sits just behind the drawer front, within its width and height."""
        fx, fy = states[:, DRAWER.start], states[:, DRAWER.start + 1]
        x, y, z, yaw = params[:, 0], params[:, 1], params[:, 2], params[:, 3]
        width = states[:, GRIPPER]
        # finger centres: the fingers move along the hand's y axis, (sin yaw, -cos yaw) in the world
        off = width / 2 + FINGER_HALF
        hit = np.zeros(len(states), dtype=bool)
        front_half_x = C.DRAWER_INNER_X / 2 + C.DRAWER_WALL
        for sgn in (1.0, -1.0):
            cx = x + sgn * off * np.sin(yaw)
            cy = y - sgn * off * np.cos(yaw)
            # extent of the finger pad in y, whatever its orientation
            half_y = np.abs(np.cos(yaw)) * FINGER_HALF + np.abs(np.sin(yaw)) * FINGER_HALF_SIDE
            behind = (cy - half_y <= fy + C.DRAWER_WALL / 2 + CONTACT_MARGIN) & (cy + half_y >= fy - C.DRAWER_WALL / 2)
            within_x = np.abs(cx - fx) <= front_half_x
            hit |= behind & within_x
        low_enough = (z > C.DRAWER_FLOOR_Z) & (z < C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT)
        return hit & low_enough & (params[:, 4] < y)
