"""How `pipe train` fits an MDE: network, optimiser, loss, early stopping and the choice of dmax.
The defaults here are the only ones (appendix Table 4); recipes and options override them."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.train.dmax import check_dmax_settings
from planner.constants import (
    DMAX_PRECISION, EARLY_STOPPING, LOSS_C1_UNDER, LOSS_C2_OVER, MDE_HIDDEN, MDE_LAYERS, MDE_LR, MDE_WEIGHT_DECAY,
)
from planner.errors import UserError
from planner.mde_meta import MAX_HIDDEN, MAX_LAYERS
from planner.schema import is_count, is_number


class TrainError(UserError):
    """A requested MDE cannot be trained (missing pair, empty table, ...)."""


@dataclass(frozen=True)
class TrainConfig:
    hidden: int = MDE_HIDDEN
    layers: int = MDE_LAYERS
    lr: float = MDE_LR
    weight_decay: float = MDE_WEIGHT_DECAY
    c1: float = LOSS_C1_UNDER  # underestimates (y > yhat)
    c2: float = LOSS_C2_OVER  # overestimates
    batch_size: int = 256
    max_epochs: int = 300
    patience: int = 20  # epochs without a val improvement before stopping (0: the first such epoch)
    min_delta: float = 0.0  # an improvement must beat the best val loss by more than this
    seed: int = 0
    # "data": chosen on the validation split (pipeline.train.dmax); "capped": the same, above Table 5
    # only on enough accepted rows; "tested": as capped, and below every validation row only on wrong
    # rows beyond chance; "paper": Table 5
    dmax: str = "tested"
    dmax_precision: float = DMAX_PRECISION
    # "augmented": stop on EARLY_STOP_FRACTION of the augmented train rows (appendix §7.3);
    # "episodes": stop on the validation episodes' raw rows
    early_stopping: str = "augmented"
    # False: one MDE per (skill, model) on every task's rows, as the paper's; True: one per task, skill
    # and model, each on its task's rows only (MDES/<task>/<skill>__<model>/), so that one task's
    # episodes cannot move another task's preconditions (the MDE features carry no task)
    per_task: bool = False

    def __post_init__(self) -> None:
        check_dmax_settings(self.dmax, self.dmax_precision)
        check_early_stopping(self.early_stopping)
        # hidden and layers at most what an MDE's loader accepts (planner/mde_meta.py)
        for name, least, most in (("hidden", 1, MAX_HIDDEN), ("layers", 1, MAX_LAYERS), ("batch_size", 1, None),
                                  ("max_epochs", 1, None), ("patience", 0, None)):
            v = getattr(self, name)
            if not is_count(v, least, most):
                bound = f"from {least} to {most}" if most else f">= {least}"
                raise TrainError(f"{name} must be an integer {bound}, got {v!r}")
        for name in ("lr", "weight_decay", "c1", "c2", "min_delta"):
            v = getattr(self, name)
            if not is_number(v, 0):
                raise TrainError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.lr == 0 or self.c1 == 0 or self.c2 == 0:
            raise TrainError("lr, c1 and c2 must be > 0")
        if not isinstance(self.per_task, bool):
            raise TrainError(f"per_task must be true or false, got {self.per_task!r}")
        if not is_count(self.seed):
            raise TrainError(f"seed must be an integer >= 0, got {self.seed!r}")


def check_early_stopping(mode: str) -> None:
    if mode not in EARLY_STOPPING:
        raise TrainError(f"unknown early-stopping split {mode!r}; choose one of {', '.join(EARLY_STOPPING)}")
