"""The task as a search domain: goal test, heuristic, generated actions, duplicate key and cost."""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np

from planner import constants as C
from planner.schema import is_count, is_number
from planner.errors import UserError
from planner.search import Action
from planner.skills import generate
from planner.state import EE, GRIPPER, POSITIONS, YAWS, State
from planner.tasks import Task

# Resolution of the duplicate-state key: states closer than this are the same search node.
KEY_POS = 0.01  # m
KEY_YAW = 0.1  # rad
KEY_WIDTH = 0.005  # m


@dataclass(frozen=True)
class PlannerSettings:
    """Limits of one search, and how many parameters each skill offers per expansion."""

    timeout_s: float = C.PLANNER_TIMEOUT_S
    max_expansions: int = C.PLANNER_MAX_EXPANSIONS
    params_per_skill: int = C.PARAMS_PER_SKILL
    # half-width (rad) of LiftAndDrop's hand-yaw spread; the original's is 0.1, wider is harder
    drop_yaw_spread: float = C.DROP_YAW_SPREAD

    def __post_init__(self) -> None:
        if not (is_number(self.timeout_s, finite=False) and self.timeout_s > 0):  # inf: expansions alone limit
            raise UserError(f"planner timeout must be a positive number of seconds, got {self.timeout_s!r}")
        if not is_count(self.max_expansions, 1):
            raise UserError(f"max expansions must be an integer >= 1, got {self.max_expansions!r}")
        if not is_count(self.params_per_skill, 1, C.MAX_PARAMS_PER_SKILL):
            raise UserError(f"parameters per skill must be an integer from 1 to {C.MAX_PARAMS_PER_SKILL}, "
                            f"got {self.params_per_skill!r}")
        if not is_number(self.drop_yaw_spread, 0, math.pi / 2):
            raise UserError(f"drop_yaw_spread must be between 0 and pi/2 rad, got {self.drop_yaw_spread!r}")


class TaskDomain:
    def __init__(self, task: Task, params_per_skill: int = C.PARAMS_PER_SKILL,
                 drop_yaw_spread: float = C.DROP_YAW_SPREAD) -> None:
        self.task = task
        self.params_per_skill = params_per_skill
        self.drop_yaw_spread = drop_yaw_spread

    def is_goal(self, state: np.ndarray) -> bool:
        return self.task.is_goal(State(state))

    def heuristic(self, state: np.ndarray) -> float:
        return self.task.heuristic(State(state))

    def actions(self, state: np.ndarray, rng: np.random.Generator) -> list[Action]:
        s = State(state)
        return [Action(skill, a) for skill in self.task.skills
                for a in generate(self.task, skill, s, rng, self.params_per_skill, self.drop_yaw_spread)]

    def state_key(self, state: np.ndarray) -> Hashable:
        v = np.asarray(state, dtype=np.float64)
        yaw = (v[list(YAWS)] + np.pi / 2) % np.pi  # the hand and the rods look alike turned by pi
        return (tuple(np.round(v[list(POSITIONS)] / KEY_POS).astype(int)), tuple(np.round(yaw / KEY_YAW).astype(int)),
                int(round(v[GRIPPER] / KEY_WIDTH)))

    def cost(self, state: np.ndarray, action: Action, next_state: np.ndarray) -> float:
        """Hand travel: horizontal distance plus vertical distance (as the original)."""
        d = np.asarray(next_state)[EE][:3] - np.asarray(state)[EE][:3]
        return float(np.hypot(d[0], d[1]) + abs(d[2]))
