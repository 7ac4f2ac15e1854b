"""Model deviation: how far a predicted next state is from the observed one."""

from __future__ import annotations

import numpy as np

from planner.state import DRAWER, EE, ROD0, ROD1


def deviation(predicted: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """d = |dee_xyz| + 0.5 (|drod0_xyz| + |drod1_xyz|) + |ddrawer_xyz| in metres.

    Positions only, as in the original. Works on single states (shape (D,)) or
    batches (shape (N, D)); returns a scalar array or shape (N,).
    """
    p = np.asarray(predicted, dtype=np.float64)
    o = np.asarray(observed, dtype=np.float64)
    diff = p - o

    def norm(sl: slice) -> np.ndarray:
        return np.linalg.norm(diff[..., sl][..., :3], axis=-1)

    return norm(EE) + 0.5 * (norm(ROD0) + norm(ROD1)) + norm(DRAWER)
