"""The declared schema of an MDE's meta.json (written by `pipe train`, read by the planner).

It lives in `planner` (not with the run-format schemas in pipeline/runs/schemas.py) because
planner/mde.py reads it and `planner` must never import `pipeline`. Sizes are capped so a
hand-edited meta cannot make loading allocate without bound before the weights are checked.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from planner.constants import DEVIATIONS, MODELS, SKILLS
from planner.features import feature_names
from planner.schema import Count, Finite, Sha256, TaskName, ThisVersion, one_of

MAX_HIDDEN = 4096  # units per hidden layer; the paper's MDE has 64
MAX_LAYERS = 32  # hidden layers; the paper's MDE has 2


MIN_STD, MAX_STD = 1e-12, 1e6  # a scaler's spread (pipe train leaves a column below MIN_STD unscaled)
MAX_ABS_DMAX = 100.0  # metres; deviations are distances in the robot's workspace
RECORD_FIELDS = ("deviation", "dataset_hash", "hyperparameters", "metrics")


def _positive_std(values: list[float]) -> list[float]:
    if any(not MIN_STD <= v <= MAX_STD for v in values):
        raise ValueError(f"std must be between {MIN_STD:g} and {MAX_STD:g} (every value is divided by it)")
    return values


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow")


class Stats(_Strict):
    mean: list[Finite]
    std: Annotated[list[Finite], AfterValidator(_positive_std)]


class Scaler(_Strict):
    features: Stats
    target: Stats


class Architecture(_Strict):
    in_dim: int = Field(ge=1)
    hidden: int = Field(ge=1, le=MAX_HIDDEN)
    layers: int = Field(ge=1, le=MAX_LAYERS)
    activation: Literal["relu"]


class Weights(_Strict):
    sha256: dict[str, Sha256]  # per weights file: only bytes with this digest are ever parsed


class PreconditionVerdicts(_Strict):
    """The learned precondition judged on the held-out test rows (pipeline.train.trainer.precondition_rates)."""

    n_judged: Count
    trusted: Count
    trusted_and_wrong: Count
    distrusted_and_right: Count


class PairMetrics(_Strict):
    """What training measured, as far as a reader uses it (eval's report.md)."""

    # empty when the table had no verdicts to judge the precondition by
    test_preconditions: Union[PreconditionVerdicts, Annotated[dict, Field(max_length=0)], None] = None
    dmax: Optional[dict[TaskName, Finite]] = None
    warnings: list[str] = Field(default_factory=list)  # printed by `pipe train`'s summary


class MDEMeta(_Strict):
    """meta.json of one `<skill>__<model>/` MDE directory."""

    schema_version: ThisVersion
    skill: one_of(SKILLS, "skill")
    model: one_of(MODELS, "model")
    tasks: list[TaskName] = Field(min_length=1)
    feature_names: list[str]
    scaler: Scaler
    architecture: Architecture
    weights: Weights
    # one threshold per task it was trained for; one chosen below every validation row may be <= 0
    # (pipeline.train.dmax)
    dmax: dict[TaskName, Annotated[float, Field(allow_inf_nan=False, ge=-MAX_ABS_DMAX, le=MAX_ABS_DMAX)]]
    # RECORD_FIELDS: what `pipe train` records beside (an MDE made elsewhere may leave them out), read
    # by train's resume and eval's report, never by the planner
    deviation: Optional[one_of(DEVIATIONS, "deviation measure")] = None
    dataset_hash: Optional[Sha256] = None
    hyperparameters: Optional[dict] = None
    metrics: Optional[PairMetrics] = None

    @model_validator(mode="after")
    def _fits_the_features(self) -> "MDEMeta":
        expected = list(feature_names(self.skill))
        if self.feature_names != expected:
            raise ValueError(f"feature names {self.feature_names!r} differ from this code's {expected!r}")
        n = len(expected)
        sc = self.scaler
        if not (len(sc.features.mean) == len(sc.features.std) == n == self.architecture.in_dim):
            raise ValueError(f"scaler.features and architecture.in_dim must match the {n} features")
        if not len(sc.target.mean) == len(sc.target.std) == 1:
            raise ValueError("scaler.target must hold one mean and one std")
        if set(self.dmax) != set(self.tasks):
            raise ValueError(f"dmax must give one threshold for each of its tasks {self.tasks}, got {sorted(self.dmax)}")
        return self
