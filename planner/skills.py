"""The skills of appendix §7.1: parameters, preconditions, parameter generators and termination tests."""

from __future__ import annotations

import math

import numpy as np

from planner import constants as C
from planner.errors import UserError
from planner.geometry import finger_rects, overlap, rod_rect
from planner.state import State, fold_half_turn, wrap_angle
from planner.tasks import Task


class SkillError(UserError):
    """An unknown skill or malformed parameters."""


def check_params(skill: str, params) -> np.ndarray:
    if skill not in C.SKILL_PARAMS:
        raise SkillError(f"unknown skill {skill!r}; choose one of {', '.join(C.SKILL_PARAMS)}")
    a = np.asarray(params, dtype=np.float64).reshape(-1)
    n = len(C.SKILL_PARAMS[skill])
    if a.shape != (n,):
        raise SkillError(f"{skill} takes {n} parameters ({', '.join(C.SKILL_PARAMS[skill])}), got {a.size}")
    if not np.all(np.isfinite(a)):
        raise SkillError(f"{skill} parameters must be finite")
    return a


def within_wrist(yaw: float) -> bool:
    """Whether the wrist reaches hand yaw `yaw` (HAND_YAW_LIMIT either way)."""
    return abs(yaw) <= C.HAND_YAW_LIMIT


def in_reach(skill: str, a: np.ndarray) -> bool:
    """Whether the arm can command checked parameters `a`: the pose (for OpenDrawer the pull's end too)
    in the workspace and the hand yaw within the wrist's range. The generators make no others."""
    if not within_wrist(a[3]) or not in_workspace(a[0], a[1], a[2]):
        return False
    return skill != "open-drawer" or in_workspace(a[0], a[4], a[2])


def check_reach(skill: str, params) -> np.ndarray:
    """Parameters given from outside the planner (`pipe world run --skill`, an imported recording's
    skills) as check_params, and in reach (in_reach); a SkillError naming what is not."""
    a = check_params(skill, params)
    if not within_wrist(a[3]):
        raise SkillError(f"{skill} hand yaw {a[3]:g} rad lies beyond the wrist's range (|yaw| <= "
                         f"{C.HAND_YAW_LIMIT} rad); give the yaw a half or whole turn nearer 0")
    if not in_reach(skill, a):
        raise SkillError(f"{skill} parameters {[float(v) for v in a]} lie outside the workspace "
                         f"(x {C.WORKSPACE_X}, y {C.WORKSPACE_Y}, z {C.WORKSPACE_Z} m)")
    return a


def in_workspace(x: float, y: float, z: float | None = None) -> bool:
    ok = C.WORKSPACE_X[0] <= x <= C.WORKSPACE_X[1] and C.WORKSPACE_Y[0] <= y <= C.WORKSPACE_Y[1]
    if z is not None:
        ok = ok and C.WORKSPACE_Z[0] <= z <= C.WORKSPACE_Z[1]
    return bool(ok)


def rods_near_gripper(state: State) -> list[int]:
    """Rods whose centre is within l/2 of the gripper (3-D): a rod in or at the hand."""
    ee = state.ee[:3]
    return [i for i in (0, 1) if np.linalg.norm(state.rod(i)[:3] - ee) < C.ROD_LENGTH / 2]


def holding(state: State) -> int | None:
    """The rod in hand: near the gripper and the gripper closed."""
    near = rods_near_gripper(state)
    if not near or state.gripper_width >= C.W_OPEN:
        return None
    return min(near, key=lambda i: float(np.linalg.norm(state.rod(i)[:2] - state.ee[:2])))


def drop_misalignment(state: State, params: np.ndarray) -> float:
    """How far (rad, 0..pi/2) a drop would leave the held rod from lying along the world x axis."""
    held = holding(state)
    if held is None:
        return math.pi / 2
    rod_yaw_after = state.rod(held)[3] + (params[3] - state.ee[3])
    return float(abs(fold_half_turn(rod_yaw_after - math.pi / 2)))


def drawer_open(state: State) -> bool:
    return bool(state.drawer[1] <= C.DRAWER_OPEN_Y)


# --- preconditions -----------------------------------------------------------------------------
def precondition(task: Task, skill: str, state: State, params) -> bool:
    """The skill's own precondition (not a model's): what the appendix says each skill needs."""
    a = check_params(skill, params)
    if skill not in task.skills:
        return False
    if not in_reach(skill, a):
        return False
    if skill == "pick":
        if rods_near_gripper(state):
            return False
        target = nearest_rod(state, a[0], a[1])
        # the rod to be grasped must lie on a surface, not lean on a wall or a rim (the original's z check)
        if state.rod(target)[2] > C.PICK_MAX_ROD_Z:
            return False
        # the open fingers at the target must not land on another rod
        fingers = finger_rects(a[0], a[1], a[3], C.GRIPPER_OPEN_WIDTH)
        for i in (0, 1):
            if i == target:
                continue
            r = state.rod(i)
            if any(overlap(f, rod_rect(r[0], r[1], r[3], margin=0.002)) for f in fingers):
                return False
        return True
    if skill == "lift-and-drop":
        return holding(state) is not None
    # open-drawer
    return task.has_drawer and not rods_near_gripper(state) and not drawer_open(state)


def nearest_rod(state: State, x: float, y: float) -> int:
    """The rod whose centre line passes closest to (x, y): the one a grasp there would take."""
    def dist(i: int) -> float:
        rx, ry, _, yaw = state.rod(i)
        axis = np.array([-math.sin(yaw), math.cos(yaw)])
        d = np.array([x - rx, y - ry])
        along = float(np.clip(d @ axis, -C.ROD_LENGTH / 2, C.ROD_LENGTH / 2))
        return float(np.linalg.norm(d - along * axis))

    return min((0, 1), key=dist)


# --- parameter generators ---------------------------------------------------------------------
def generate(task: Task, skill: str, state: State, rng: np.random.Generator, n: int = C.PARAMS_PER_SKILL,
             drop_yaw_spread: float = C.DROP_YAW_SPREAD) -> list[np.ndarray]:
    """Up to n parameter vectors for the skill that satisfy its precondition."""
    m = 2 * n + 2  # oversample: some candidates fail the precondition
    if skill == "pick":
        cands = _pick_candidates(task, state, rng)
    elif skill == "lift-and-drop":
        cands = _drop_candidates(task, state, rng, m, drop_yaw_spread)
    elif skill == "open-drawer":
        cands = _drawer_candidates(state, rng, m)
    else:
        raise SkillError(f"unknown skill {skill!r}")
    return [c for c in cands if precondition(task, skill, state, c)][:n]


def reachable_hand_yaw(yaw: float, current: float) -> float | None:
    """Of the hand yaws equivalent to `yaw` under a half turn, the one nearest the current yaw within
    the wrist's range (None if there is none)."""
    options = [yaw + k * math.pi for k in range(-3, 4)]
    reachable = [h for h in options if within_wrist(h)]
    return min(reachable, key=lambda h: abs(h - current)) if reachable else None


def _pick_candidates(task: Task, state: State, rng) -> list[np.ndarray]:
    """The original's grasps: the target rod's centre and 1 cm from each end, across its narrow axis,
    each with the two hand yaws a half turn apart where the wrist reaches them; in random order."""
    x, y, z, yaw = state.rod(task.target_rod)
    axis = np.array([-math.sin(yaw), math.cos(yaw)])  # the rod's long axis
    across = float(fold_half_turn(yaw + math.pi / 2))
    yaws = [across] + [h for h in (across + math.pi, across - math.pi) if within_wrist(h)][:1]
    zg = max(float(z), C.ROD_HEIGHT / 2)
    cands = [np.array([x + o * axis[0], y + o * axis[1], zg, h]) for o in C.GRASP_OFFSETS for h in yaws]
    order = rng.permutation(len(cands))
    return [cands[i] for i in order]


def _drop_candidates(task: Task, state: State, rng, n: int, yaw_spread: float) -> list[np.ndarray]:
    """The hand over the goal point: uniform in radius up to DROP_RADIUS at the drop height, its yaw
    along the goal's long side plus a spread; no compensation of where the rod sits in the hand."""
    if holding(state) is None:
        return []
    goal = task.drop_point(state)
    out = []
    for _ in range(n):
        r, th = rng.uniform(0.0, C.DROP_RADIUS), rng.uniform(-math.pi, math.pi)
        yaw = C.DROP_YAW_CENTRE + rng.uniform(-yaw_spread, yaw_spread)
        hand = reachable_hand_yaw(yaw, float(state.ee[3]))
        if hand is None:
            continue
        out.append(np.array([goal[0] + r * math.cos(th), goal[1] + r * math.sin(th), C.DROP_HEIGHT, hand]))
    return out


def _drawer_candidates(state: State, rng, n: int) -> list[np.ndarray]:
    """Behind the front, 1 cm off centre, 4 cm above the bottom, parallel to the front; pull y_open."""
    fx, fy, _ = state.drawer
    x = fx + C.DRAWER_GRASP_X_OFFSET
    y0 = fy + C.DRAWER_GRASP_BEHIND_FRONT
    z = C.DRAWER_FLOOR_Z + C.DRAWER_GRASP_ABOVE_BOTTOM
    return [np.array([x, y0, z, math.pi / 2, y0 - rng.uniform(*C.Y_OPEN_RANGE)]) for _ in range(n)]


# --- termination ----------------------------------------------------------------------------------
def goal_pose(skill: str, params: np.ndarray) -> tuple[np.ndarray, float]:
    """The end-effector pose at which the skill ends."""
    if skill == "open-drawer":
        return np.array([params[0], params[4], params[2]]), float(params[3])
    return np.array(params[:3]), float(params[3])


def terminated(skill: str, params: np.ndarray, ee_pos: np.ndarray, ee_yaw: float, width: float) -> bool:
    """Termination conditions of appendix §7.1, on the robot's own (proprioceptive) pose and width."""
    pos, yaw = goal_pose(skill, params)
    if np.linalg.norm(np.asarray(ee_pos) - pos) >= C.EPS_P:
        return False
    if abs(wrap_angle(2 * (ee_yaw - yaw))) / 2 >= C.EPS_PSI:  # the hand is symmetric under pi
        return False
    if skill == "pick":
        return width <= C.ROD_WIDTH + C.GRIPPER_CLOSED_TOL
    if skill == "lift-and-drop":
        return width > C.W_OPEN
    return True
