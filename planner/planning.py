"""Planning methods put together: which models each method uses, their preconditions, and running a
plan in the world."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner import constants as C
from planner.domain import PlannerSettings, TaskDomain
from planner.methods import method_spec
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
    """One instance of each model of a task for a job (the simulator keeps a warm client). With
    `sim_workers` > 1 the simulator's predictions run in that many warm workers (local processes, or
    Ray actors with `sim_backend` "ray"), shared by every pool of the process
    (planner.models.sim_pools) and left running when this pool closes."""

    def __init__(self, task: Task, sim_workers: int = 1, sim_backend: str = "process") -> None:
        self.task = task
        self.sim_workers = sim_workers
        self.sim_backend = sim_backend
        self._models: dict[str, TransitionModel] = {}

    def get(self, name: str) -> TransitionModel:
        if name == "simulator" and self.sim_workers > 1:
            from planner.models.sim_pools import simulator_pool

            return simulator_pool(self.task, self.sim_workers, self.sim_backend)
        if name not in self._models:
            self._models[name] = make_model(name, self.task)
        return self._models[name]

    def __enter__(self) -> "ModelPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for m in self._models.values():
            close = getattr(m, "close", None)
            if close:
                close()
        self._models.clear()


def search_models(method: str, pool: ModelPool, preconditions: Preconditions | None) -> tuple[list[SearchModel], tuple[float, ...]]:
    """The models a method plans with, slowest first, and their queue weights (planner.methods)."""
    spec = method_spec(method)
    names = C.TASK_MODELS[pool.task.name]
    chosen = spec.select(names)
    pre = preconditions if spec.use_preconditions else None
    weights = C.QUEUE_WEIGHTS[pool.task.name]
    return [SearchModel(pool.get(n), pre) for n in chosen], tuple(weights[: len(chosen)])


def plan_from(task: Task, start: State, method: str, pool: ModelPool, preconditions: Preconditions | None,
              settings: PlannerSettings, seed: int, on_expand=None) -> SearchResult:
    """Plan from an observed start; `on_expand(queue, state)` sees every expansion (for search-tree plots)."""
    models, weights = search_models(method, pool, preconditions)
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


@dataclass
class PlanOutcome:
    """A plan searched from an observed start and what executing it in the world did."""

    result: SearchResult
    execution: PlanExecution | None  # None when no plan was found

    @property
    def goal_reached(self) -> bool:
        return bool(self.execution and self.execution.goal_reached)

    def to_dict(self) -> dict:
        """The plan and its statistics, JSON-serialisable (a trial line, `pipe plan --json`)."""
        st = self.result.stats
        return {
            "plan_found": self.result.plan_found,
            "goal_reached": self.goal_reached,
            "stop_reason": self.result.stop_reason,
            "planning_time_s": st.planning_time_s,
            "expansions": st.expansions,
            "model_evals": st.model_evals,
            "time_in_model_s": st.time_in_model_s,
            "plan": [{"skill": s.skill, "model": s.model, "params": [float(x) for x in s.params]}
                     for s in self.result.steps],
            "aborted_at": None if self.execution is None else self.execution.aborted_at,
        }


def plan_and_execute(world: World, task: Task, start: State, method: str, pool: ModelPool,
                     preconditions: Preconditions | None, settings: PlannerSettings, seed: int,
                     on_expand=None) -> PlanOutcome:
    """Plan from `start` (the world's observation after reset) and run the plan in `world`."""
    result = plan_from(task, start, method, pool, preconditions, settings, seed, on_expand=on_expand)
    execution = execute_plan(world, task, start, result.steps) if result.plan_found else None
    return PlanOutcome(result, execution)
