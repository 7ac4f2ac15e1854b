"""How `pipe train` fits an MDE: network, optimiser, loss, early stopping and the choice of dmax.
The defaults here are the only ones (appendix Table 4); recipes and options override them."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from pipeline.train.dmax import DMAX_MODES
from planner.constants import (
    DMAX_PRECISION, EARLY_STOPPING, LOSS_C1_UNDER, LOSS_C2_OVER, MDE_HIDDEN, MDE_LAYERS, MDE_LR, MDE_WEIGHT_DECAY,
)
from planner.errors import UserError
from planner.mde_meta import MAX_HIDDEN, MAX_LAYERS
from planner.schema import Bool, Int, Number, Seed, config, one_of


class TrainError(UserError):
    """A requested MDE cannot be trained (missing pair, empty table, ...)."""


Weight = Annotated[Number, Field(gt=0)]


@config
class TrainConfig:
    # hidden and layers at most what an MDE's loader accepts (planner/mde_meta.py)
    hidden: Annotated[Int, Field(ge=1, le=MAX_HIDDEN)] = MDE_HIDDEN
    layers: Annotated[Int, Field(ge=1, le=MAX_LAYERS)] = MDE_LAYERS
    lr: Weight = MDE_LR
    weight_decay: Annotated[Number, Field(ge=0)] = MDE_WEIGHT_DECAY
    c1: Weight = LOSS_C1_UNDER  # underestimates (y > yhat)
    c2: Weight = LOSS_C2_OVER  # overestimates
    batch_size: Annotated[Int, Field(ge=1)] = 256
    max_epochs: Annotated[Int, Field(ge=1)] = 300
    # epochs without a val improvement before stopping (0: the first such epoch)
    patience: Annotated[Int, Field(ge=0)] = 20
    min_delta: Annotated[Number, Field(ge=0)] = 0.0  # an improvement must beat the best val loss by more than this
    seed: Seed = 0
    # "data": chosen on the validation split (pipeline.train.dmax); "capped": the same, above Table 5
    # only on enough accepted rows; "tested": as capped, and below every validation row only on wrong
    # rows beyond chance; "paper": Table 5
    dmax: one_of(DMAX_MODES, "dmax mode") = "tested"
    dmax_precision: Annotated[Number, Field(gt=0, le=1)] = DMAX_PRECISION  # the precision target of the choice
    # "augmented": stop on EARLY_STOP_FRACTION of the augmented train rows (appendix §7.3);
    # "episodes": stop on the validation episodes' raw rows
    early_stopping: one_of(EARLY_STOPPING, "early-stopping split") = "augmented"
    # False: one MDE per (skill, model) on every task's rows, as the paper's; True: one per task, skill
    # and model, each on its task's rows only (MDES/<task>/<skill>__<model>/), so that one task's
    # episodes cannot move another task's preconditions (the MDE features carry no task)
    per_task: Bool = False
