"""What `pipe augment` does to the training split: how many noisy copies, how much noise, which
deviation labels the rows. The defaults here are the only ones; recipes and options override them."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Annotated

from pydantic import Field

from planner.constants import DEVIATIONS, NOISE_PARAM_SIGMA, NOISE_STATE_SIGMA
from planner.schema import Int, Number, Seed, config, one_of

# Yaw parameters get angular noise, not the 3 cm of positions: 2 degrees, about twice the
# perception noise on yaw, small next to the 5 degree yaw tolerance of the skills.
NOISE_YAW_SIGMA = math.radians(2.0)
MAX_NOISE_COPIES = 10_000  # the paper makes 20; more would hold every table in memory many times over


Sigma = Annotated[Number, Field(ge=0)]


@config
class AugmentConfig:
    seed: Seed = 0
    n_noise: Annotated[Int, Field(ge=0, le=MAX_NOISE_COPIES)] = 20  # noisy copies of the swap-doubled training set
    state_sigma: Sigma = NOISE_STATE_SIGMA
    param_sigma: Sigma = NOISE_PARAM_SIGMA
    yaw_sigma: Sigma = NOISE_YAW_SIGMA
    deviation: one_of(DEVIATIONS, "deviation") = "contact"  # the label's measure

    def as_dict(self) -> dict:
        return asdict(self)
