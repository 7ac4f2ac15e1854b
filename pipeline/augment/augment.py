"""Training-split augmentation: rod swap, then seeded Gaussian noise (paper appendix §7.3).

Labels are copied unchanged: the swap assumes the deviation does not depend on
which rod is called rod0, and the noise stands in for perception error.
Features are always recomputed from the (swapped / noisy) state, never edited.
"""

from __future__ import annotations

import zlib

import numpy as np

from pipeline.augment.config import AugmentConfig
from pipeline.augment.source import PairRows
from planner.constants import SKILL_PARAMS
from planner.pairs import pair_name
from planner.state import INDEX, OBJECTS, ROD0, ROD1

# Noise goes on x, y, z of the three objects the features are computed from; the gripper
# width, yaws and drawer slots do not enter the features, so they stay as observed.
STATE_NOISE_COLUMNS = tuple(INDEX[f"{o}_{c}"] for o in OBJECTS for c in ("x", "y", "z"))
POSITION_PARAMS = frozenset({"x", "y", "z", "y_final"})
ANGLE_PARAMS = frozenset({"yaw"})


def swap_rod_slots(states: np.ndarray) -> np.ndarray:
    """Copy of `states` (N, D) with the rod0 and rod1 pose slots exchanged (an involution)."""
    out = np.array(states, dtype=np.float64, copy=True)
    out[:, ROD0], out[:, ROD1] = states[:, ROD1], states[:, ROD0]
    return out


def rod_swap(rows: PairRows) -> PairRows:
    """The rows with rods exchanged, labelled `swap` (labels unchanged)."""
    out = rows.take(slice(None))
    out.states = swap_rod_slots(rows.states)
    out.augmentation = np.full(len(rows), "swap", dtype=object)
    return out


def param_sigmas(skill: str, config: AugmentConfig) -> np.ndarray:
    """Noise std per parameter of `skill`: positions in metres, yaw in radians."""
    sig = []
    for p in SKILL_PARAMS[skill]:
        if p in POSITION_PARAMS:
            sig.append(config.param_sigma)
        elif p in ANGLE_PARAMS:
            sig.append(config.yaw_sigma)
        else:  # a new parameter kind must be classified, not silently noised as a position
            raise ValueError(f"no noise rule for parameter {p!r} of {skill}")
    return np.array(sig, dtype=np.float64)


def noisy_copies(rows: PairRows, skill: str, n: int, rng: np.random.Generator, config: AugmentConfig) -> PairRows:
    """`n` noisy copies of `rows` (copy-major order), labelled `noise`."""
    if n == 0 or len(rows) == 0:
        return rows.take(np.zeros(0, dtype=np.int64))
    idx = np.tile(np.arange(len(rows)), n)
    out = rows.take(idx)
    cols = np.array(STATE_NOISE_COLUMNS)
    out.states[:, cols] += rng.normal(0.0, config.state_sigma, size=(len(idx), len(cols)))
    out.params = out.params + rng.normal(0.0, 1.0, size=out.params.shape) * param_sigmas(skill, config)
    out.augmentation = np.full(len(idx), "noise", dtype=object)
    return out


def pair_rng(config: AugmentConfig, skill: str, model: str) -> np.random.Generator:
    """One generator per pair, keyed by names (crc32 is stable across processes)."""
    key = zlib.crc32(pair_name(skill, model).encode())
    return np.random.default_rng(np.random.SeedSequence([int(config.seed), key]))


def augment_train(rows: PairRows, skill: str, model: str, config: AugmentConfig) -> PairRows:
    """Original + swap, then `n_noise` noisy copies of that doubled set."""
    doubled = PairRows.concat([rows, rod_swap(rows)])
    noisy = noisy_copies(doubled, skill, config.n_noise, pair_rng(config, skill, model), config)
    return PairRows.concat([doubled, noisy])
