"""Transition models: what each skill is predicted to do, from an observed state and parameters."""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from planner.tasks import Task


class TransitionModel(Protocol):
    name: str

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Next states (N, D) for states (N, D) and parameters (N, P)."""
        ...


class TimedModel:
    """Wraps a model and keeps its wall time per prediction (one row of a batch = one prediction)."""

    def __init__(self, model: TransitionModel) -> None:
        self.model = model
        self.name = model.name
        self.calls = 0
        self.seconds = 0.0

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.model.predict_batch(skill, states, params)
        self.seconds += time.perf_counter() - t0
        self.calls += len(states)
        return out


def make_model(name: str, task: Task, **kwargs) -> TransitionModel:
    """A model by its name (planner.constants.MODELS)."""
    from planner.models.analytical import AnalyticalDrawer, AnalyticalPickPlace
    from planner.models.simulator import SimulatorModel

    if name == "simulator":
        return SimulatorModel(task, **kwargs)
    if name == "analytical-pick-place":
        return AnalyticalPickPlace(task)
    if name == "analytical-drawer":
        return AnalyticalDrawer(task)
    from planner.errors import UserError

    raise UserError(f"unknown model {name!r}; choose one of simulator, analytical-pick-place, analytical-drawer")
