"""The two tasks: start-state distributions, goal tests and heuristics (appendix §7.4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import constants as C
from planner.geometry import Rect, box_rect, drawer_sweep_rect, inside, overlap, rod_rect
from planner.errors import UserError
from planner.state import State


class TaskError(UserError):
    """A task name or task setting that does not exist."""


@dataclass(frozen=True)
class StartConfig:
    """What the world needs to set up an episode (true poses, before any noise)."""

    rods: tuple[tuple[float, float, float], tuple[float, float, float]]  # (x, y, yaw) per rod
    ee: tuple[float, float, float, float]  # x, y, z, yaw
    gripper_width: float


@dataclass(frozen=True)
class Task:
    name: str
    target_rod: int = 0

    def __post_init__(self) -> None:
        if self.name not in C.TASKS:
            raise TaskError(f"unknown task {self.name!r}; choose one of {', '.join(C.TASKS)}")
        if self.target_rod not in (0, 1):
            raise TaskError("target_rod must be 0 or 1")

    @property
    def has_drawer(self) -> bool:
        return self.name == "rod-in-drawer"

    @property
    def skills(self) -> tuple[str, ...]:
        return C.TASK_SKILLS[self.name]

    @property
    def models(self) -> tuple[str, ...]:
        return C.TASK_MODELS[self.name]

    # --- start states -----------------------------------------------------------------
    def sample_start(self, rng: np.random.Generator) -> StartConfig:
        """Two rods lying flat, apart from each other and from the fixtures."""
        xr, yr = (C.DRAWER_ROD_X, C.DRAWER_ROD_Y) if self.has_drawer else (C.BOX_ROD_X, C.BOX_ROD_Y)
        fixture = drawer_sweep_rect(C.FIXTURE_CLEARANCE) if self.has_drawer else box_rect(C.FIXTURE_CLEARANCE)
        def draw() -> tuple[float, float, float]:
            return float(rng.uniform(*xr)), float(rng.uniform(*yr)), float(rng.uniform(*C.ROD_YAW))

        def clear_of_fixture(r) -> bool:
            return not overlap(rod_rect(*r), fixture)

        for _ in range(200):  # rejection sampling; the ranges leave room, so this ends in a few tries
            a = draw()
            if not clear_of_fixture(a):
                continue
            for _ in range(50):
                b = draw()
                if clear_of_fixture(b) and not overlap(rod_rect(*b), rod_rect(*a, margin=C.ROD_CLEARANCE)):
                    break
            else:
                continue
            break
        else:
            raise TaskError("could not place two rods apart from each other")
        rods = (a, b)
        ee = (*C.EE_START, 0.0)
        return StartConfig(rods, ee, C.GRIPPER_OPEN_WIDTH)

    # --- goal --------------------------------------------------------------------------
    def drop_point(self, state: State) -> np.ndarray:
        """Where the target rod should go: the box centre, or the middle of the drawer's exposed part."""
        if not self.has_drawer:
            return np.array(C.BOX_CENTER)
        fx, fy, _ = state.drawer
        fy_eff = min(fy, C.DRAWER_OPEN_Y)  # as if the drawer were opened as far as it must be
        return np.array([fx, (fy_eff + C.DRAWER_WALL + C.CHEST_FRONT_Y) / 2])

    def goal_region(self, state: State) -> tuple[Rect, float]:
        """Where a rod must lie to be in the goal: the inner footprint of the box or of the drawer,
        and the height of a rod's centre lying flat on its floor."""
        if not self.has_drawer:
            return Rect(*C.BOX_CENTER, C.BOX_INNER[0] / 2, C.BOX_INNER[1] / 2, 0.0), C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2
        fx, fy, _ = state.drawer
        y0, y1 = fy + C.DRAWER_WALL / 2, fy + C.DRAWER_LENGTH - C.DRAWER_WALL / 2
        return Rect(fx, (y0 + y1) / 2, C.DRAWER_INNER_X / 2, (y1 - y0) / 2, 0.0), C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2

    def rod_in_goal(self, state: State, rod: int) -> bool:
        """The rod rests on the goal's floor: its whole footprint inside the inner walls and its centre
        within FLAT_Z_TOL of lying flat there (a rod leaning on a rim or an edge is not in)."""
        x, y, z, yaw = state.rod(rod)
        region, flat_z = self.goal_region(state)
        return bool(inside(rod_rect(x, y, yaw), region) and z <= flat_z + C.FLAT_Z_TOL)

    def is_goal(self, state: State) -> bool:
        if self.has_drawer and state.drawer[1] > C.DRAWER_OPEN_Y:
            return False
        return self.rod_in_goal(state, self.target_rod)

    def heuristic(self, state: State) -> float:
        """Appendix §7.4: distance of the target rod to the goal (+ how far the drawer still must open)."""
        rod = state.rod(self.target_rod)
        if not self.has_drawer:
            goal = np.array([*C.BOX_CENTER, C.BOX_HEURISTIC_Z])
            return float(np.linalg.norm(rod[:3] - goal))
        d_rod = float(np.linalg.norm(rod[:2] - self.drop_point(state)))
        return d_rod + max(0.0, float(state.drawer[1]) - C.DRAWER_OPEN_Y)
