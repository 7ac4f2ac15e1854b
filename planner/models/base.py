"""Transition models: what each skill is predicted to do, from an observed state and parameters."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from planner.tasks import Task


class TransitionModel(Protocol):
    name: str

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Next states (N, D) for states (N, D) and parameters (N, P)."""
        ...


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
