"""What `pipe augment` does to the training split: how many noisy copies, how much noise, which
deviation labels the rows. The defaults here are the only ones; recipes and options override them."""

from __future__ import annotations

import math
from dataclasses import dataclass


from planner.constants import DEVIATIONS, NOISE_PARAM_SIGMA, NOISE_STATE_SIGMA
from planner.errors import UserError
from planner.schema import is_count, is_number

# Yaw parameters get angular noise, not the 3 cm of positions: 2 degrees, about twice the
# perception noise on yaw, small next to the 5 degree yaw tolerance of the skills.
NOISE_YAW_SIGMA = math.radians(2.0)
MAX_NOISE_COPIES = 10_000  # the paper makes 20; more would hold every table in memory many times over


def _check_seed(seed) -> None:
    if not is_count(seed):
        raise UserError(f"seed must be an integer >= 0, got {seed!r}")


@dataclass(frozen=True)
class AugmentConfig:
    seed: int = 0
    n_noise: int = 20  # noisy copies of the swap-doubled training set
    state_sigma: float = NOISE_STATE_SIGMA
    param_sigma: float = NOISE_PARAM_SIGMA
    yaw_sigma: float = NOISE_YAW_SIGMA
    deviation: str = "contact"  # the label's measure, one of planner.constants.DEVIATIONS

    def __post_init__(self) -> None:
        _check_seed(self.seed)
        if self.deviation not in DEVIATIONS:
            raise UserError(f"unknown deviation {self.deviation!r}; choose one of {', '.join(DEVIATIONS)}")
        if not is_count(self.n_noise, 0, MAX_NOISE_COPIES):
            raise UserError(f"n_noise must be an integer from 0 to {MAX_NOISE_COPIES}, got {self.n_noise!r}")
        for name in ("state_sigma", "param_sigma", "yaw_sigma"):
            v = getattr(self, name)
            if not is_number(v, 0):
                raise UserError(f"{name} must be a finite number >= 0, got {v!r}")

    def as_dict(self) -> dict:
        return {
            "seed": int(self.seed),
            "n_noise": int(self.n_noise),
            "state_sigma": float(self.state_sigma),
            "param_sigma": float(self.param_sigma),
            "yaw_sigma": float(self.yaw_sigma),
            "deviation": self.deviation,
        }
