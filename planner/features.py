"""MDE input features: xy distances ee-rod0, ee-rod1, rod0-rod1, then the skill parameters."""

from __future__ import annotations

import numpy as np

from planner.constants import SKILL_PARAMS
from planner.state import EE, ROD0, ROD1

DISTANCE_FEATURES = ("dist_ee_rod0", "dist_ee_rod1", "dist_rod0_rod1")


def feature_names(skill: str) -> tuple[str, ...]:
    return DISTANCE_FEATURES + tuple(f"param_{p}" for p in SKILL_PARAMS[skill])


def features(states: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Feature matrix (N, 3 + n_params) from states (N, D) and parameters (N, n_params)."""
    s = np.atleast_2d(np.asarray(states, dtype=np.float64))
    a = np.atleast_2d(np.asarray(params, dtype=np.float64))
    ee, r0, r1 = s[:, EE][:, :2], s[:, ROD0][:, :2], s[:, ROD1][:, :2]
    d = np.stack(
        [np.linalg.norm(ee - r0, axis=1), np.linalg.norm(ee - r1, axis=1), np.linalg.norm(r0 - r1, axis=1)],
        axis=1,
    )
    return np.concatenate([d, a], axis=1)
