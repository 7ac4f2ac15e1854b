"""The task as a search domain: goal test, heuristic, generated actions, duplicate key and cost."""

from __future__ import annotations

import math
from collections.abc import Hashable
from typing import Annotated

import numpy as np
from pydantic import Field

from planner import constants as C
from planner.schema import Int, Number, Real, config
from planner.search import Action
from planner.skills import generate
from planner.state import EE, GRIPPER, POSITIONS, YAWS, State
from planner.tasks import Task

# Resolution of the duplicate-state key: states closer than this are the same search node.
KEY_POS = 0.01  # m
KEY_YAW = 0.1  # rad
KEY_WIDTH = 0.005  # m


@config
class PlannerSettings:
    """Limits of one search, and how many parameters each skill offers per expansion."""

    timeout_s: Annotated[Real, Field(gt=0)] = C.PLANNER_TIMEOUT_S  # inf: expansions alone limit the search
    max_expansions: Annotated[Int, Field(ge=1)] = C.PLANNER_MAX_EXPANSIONS
    params_per_skill: Annotated[Int, Field(ge=1, le=C.MAX_PARAMS_PER_SKILL)] = C.PARAMS_PER_SKILL
    # half-width (rad) of LiftAndDrop's hand-yaw spread; the original's is 0.1, wider is harder
    drop_yaw_spread: Annotated[Number, Field(ge=0, le=math.pi / 2)] = C.DROP_YAW_SPREAD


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
