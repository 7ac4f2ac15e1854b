"""Planning methods put together: which models each method uses, their preconditions, and running a
plan in the world."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner import constants as C
from planner.domain import PlannerSettings, TaskDomain
from planner.errors import UserError
from planner.models.base import TransitionModel, make_model
from planner.records import PlanStep
from planner.search import SearchResult, plan
from planner.skills import precondition as skill_precondition
from planner.state import State
from planner.tasks import Task
from planner.world.world import StepInfo, World


class Preconditions(Protocol):
    """Model preconditions, e.g. learned MDEs: a bool per row of a batch."""

    def precondition(self, skill: str, model: str, states: np.ndarray, params: np.ndarray) -> np.ndarray: ...


class SearchModel:
    """A transition model as the search sees it: batched prediction plus its precondition."""

    def __init__(self, model: TransitionModel, preconditions: Preconditions | None = None) -> None:
        self.model = model
        self.name = model.name
        self.preconditions = preconditions

    def predict(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        return self.model.predict_batch(skill, states, params)

    def precondition(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        if self.preconditions is None:
            return np.ones(len(states), dtype=bool)
        return self.preconditions.precondition(skill, self.name, states, params)


class ModelPool:
    """One instance of each model of a task, shared by every plan (the simulator keeps a warm client)."""

    def __init__(self, task: Task) -> None:
        self.task = task
        self._models: dict[str, TransitionModel] = {}

    def get(self, name: str) -> TransitionModel:
        if name not in self._models:
            self._models[name] = make_model(name, self.task)
        return self._models[name]

    def close(self) -> None:
        for m in self._models.values():
            close = getattr(m, "close", None)
            if close:
                close()
        self._models.clear()


def check_method(method: str) -> str:
    if method not in C.METHODS:
        raise UserError(f"unknown method {method!r}; choose one of {', '.join(C.METHODS)}")
    return method


def search_models(method: str, pool: ModelPool, preconditions: Preconditions | None) -> tuple[list[SearchModel], tuple[float, ...]]:
    """The models a method plans with, slowest first, and their queue weights."""
    task = pool.task
    names = C.TASK_MODELS[task.name]
    weights = C.QUEUE_WEIGHTS[task.name]
    if method == "simulator-only":
        return [SearchModel(pool.get("simulator"))], weights[:1]
    if method == "analytical-only":
        # the fastest model for every skill, as the paper's analytical baselines (one model each)
        return [SearchModel(pool.get(names[-1]))], weights[:1]
    pre = preconditions if method in ("ours", "one-queue") else None
    return [SearchModel(pool.get(n), pre) for n in names], weights


def plan_from(task: Task, start: State, method: str, pool: ModelPool, preconditions: Preconditions | None,
              settings: PlannerSettings, seed: int, on_expand=None) -> SearchResult:
    """Plan from an observed start; `on_expand(queue, state)` sees every expansion (for search-tree plots)."""
    models, weights = search_models(check_method(method), pool, preconditions)
    return plan(TaskDomain(task, settings.params_per_skill, settings.drop_yaw_spread), models, start.vec, method, weights=weights,
                epsilon=C.EPSILON[task.name], timeout_s=settings.timeout_s,
                max_expansions=settings.max_expansions, seed=seed, on_expand=on_expand)


@dataclass
class ExecutedStep:
    step: PlanStep
    before: State  # observed
    after: State  # observed
    info: StepInfo


@dataclass
class PlanExecution:
    steps: list[ExecutedStep] = field(default_factory=list)
    aborted_at: int | None = None  # index of the first step whose skill precondition failed
    goal_reached: bool = False  # judged by the world on its true poses


def execute_plan(world: World, task: Task, start: State, steps: list[PlanStep]) -> PlanExecution:
    """Run the plan's skills open loop; stop where a skill's own precondition fails on the observed state."""
    out = PlanExecution()
    obs = start
    for i, step in enumerate(steps):
        if not skill_precondition(task, step.skill, obs, step.params):
            out.aborted_at = i
            break
        nxt, info = world.execute(step.skill, step.params)
        out.steps.append(ExecutedStep(step, obs, nxt, info))
        obs = nxt
    out.goal_reached = bool(world.goal_reached())
    return out
