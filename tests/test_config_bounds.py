"""The config dataclasses (recipes' sections and the options that override them) at their declared
bounds: each limit's edge accepted, the value just past it refused, by the field's name; a bool is no
number, a float no integer, and text no number."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from pydantic import ValidationError

import planner.constants as C
from pipeline.augment.config import MAX_NOISE_COPIES, AugmentConfig
from pipeline.recipe import MAX_COMMITTEE, CollectConfig, EvalConfig, RoundsConfig
from pipeline.runs.schemas import MAX_EPISODE, MAX_TRIALS
from pipeline.train.config import TrainConfig
from planner.domain import PlannerSettings
from planner.mde_meta import MAX_HIDDEN, MAX_LAYERS

TINY = 1e-12  # the smallest step past a strict bound that the tests take

# (config, field, accepted at the edge, refused just past it)
BOUNDS = [
    (TrainConfig, "hidden", 1, 0), (TrainConfig, "hidden", MAX_HIDDEN, MAX_HIDDEN + 1),
    (TrainConfig, "layers", 1, 0), (TrainConfig, "layers", MAX_LAYERS, MAX_LAYERS + 1),
    (TrainConfig, "lr", TINY, 0.0), (TrainConfig, "c1", TINY, 0.0), (TrainConfig, "c2", TINY, 0.0),
    (TrainConfig, "weight_decay", 0.0, -TINY), (TrainConfig, "batch_size", 1, 0), (TrainConfig, "max_epochs", 1, 0),
    (TrainConfig, "patience", 0, -1), (TrainConfig, "min_delta", 0.0, -TINY), (TrainConfig, "seed", 0, -1),
    (TrainConfig, "dmax_precision", 1.0, 1.0 + 1e-9), (TrainConfig, "dmax_precision", TINY, 0.0),
    (AugmentConfig, "n_noise", 0, -1), (AugmentConfig, "n_noise", MAX_NOISE_COPIES, MAX_NOISE_COPIES + 1),
    (AugmentConfig, "state_sigma", 0.0, -TINY), (AugmentConfig, "param_sigma", 0.0, -TINY),
    (AugmentConfig, "yaw_sigma", 0.0, -TINY), (AugmentConfig, "seed", 0, -1),
    (PlannerSettings, "timeout_s", TINY, 0.0), (PlannerSettings, "max_expansions", 1, 0),
    (PlannerSettings, "params_per_skill", 1, 0),
    (PlannerSettings, "params_per_skill", C.MAX_PARAMS_PER_SKILL, C.MAX_PARAMS_PER_SKILL + 1),
    (PlannerSettings, "drop_yaw_spread", 0.0, -TINY), (PlannerSettings, "drop_yaw_spread", math.pi / 2, math.pi / 2 + 1e-9),
    (EvalConfig, "trials", 1, 0), (EvalConfig, "trials", MAX_TRIALS, MAX_TRIALS + 1), (EvalConfig, "sim_workers", 1, 0),
    (CollectConfig, "sim_workers", 1, 0),
    (CollectConfig, "episodes", {"rod-in-box": 1}, {"rod-in-box": 0}),
    (CollectConfig, "episodes", {"rod-in-box": MAX_EPISODE}, {"rod-in-box": MAX_EPISODE + 1}),
    (RoundsConfig, "rounds", 1, 0), (RoundsConfig, "explore_band", 0.0, -TINY),
    (RoundsConfig, "explore_band", 10.0, 10.0 + 1e-9),
]


def _id(row) -> str:
    cls, name, ok, _ = row
    return f"{cls.__name__}.{name}={ok}"


@pytest.mark.parametrize("cls, name, ok, bad", BOUNDS, ids=[_id(r) for r in BOUNDS])
def test_each_bound_takes_its_edge_and_refuses_the_value_past_it(cls, name, ok, bad):
    assert getattr(cls(**{name: ok}), name) == ok
    assert getattr(replace(cls(), **{name: ok}), name) == ok  # options override a recipe's section by replace
    with pytest.raises(ValidationError) as e:
        cls(**{name: bad})
    assert e.value.errors()[0]["loc"][0] == name


def test_a_committee_is_bounded_and_only_for_disagreement():
    assert RoundsConfig(explore=C.DISAGREEMENT, committee=MAX_COMMITTEE).committee == MAX_COMMITTEE
    assert RoundsConfig(explore=C.DISAGREEMENT, committee=2).committee == 2
    for explore, committee in ((C.DISAGREEMENT, MAX_COMMITTEE + 1), (C.DISAGREEMENT, 1), ("widen", 2)):
        with pytest.raises(ValidationError):
            RoundsConfig(explore=explore, committee=committee)


@pytest.mark.parametrize("cls, name, bad", [
    (TrainConfig, "hidden", True), (TrainConfig, "hidden", 64.0), (TrainConfig, "hidden", "64"),
    (TrainConfig, "lr", "0.001"), (TrainConfig, "lr", True), (TrainConfig, "lr", math.inf), (TrainConfig, "lr", math.nan),
    (TrainConfig, "per_task", 1), (TrainConfig, "dmax", "table"), (TrainConfig, "early_stopping", "never"),
    (AugmentConfig, "n_noise", 2.0), (AugmentConfig, "deviation", "euclid"), (AugmentConfig, "state_sigma", math.inf),
    (PlannerSettings, "timeout_s", math.nan), (PlannerSettings, "max_expansions", False),
    (EvalConfig, "trials", "10"), (RoundsConfig, "one_shot", "yes"), (RoundsConfig, "rounds", 2.0),
])
def test_a_value_of_the_wrong_kind_is_refused(cls, name, bad):
    with pytest.raises(ValidationError) as e:
        cls(**{name: bad})
    assert e.value.errors()[0]["loc"][0] == name


def test_a_time_limit_may_be_infinite_and_every_default_is_valid():
    assert PlannerSettings(timeout_s=math.inf).timeout_s == math.inf  # expansions alone limit the search
    for cls in (TrainConfig, AugmentConfig, PlannerSettings, EvalConfig, CollectConfig, RoundsConfig):
        assert replace(cls()) == cls()


def test_an_unknown_key_is_refused():
    for cls in (TrainConfig, AugmentConfig, PlannerSettings, EvalConfig, CollectConfig, RoundsConfig):
        with pytest.raises(ValidationError):
            cls(epochs=3)


def test_the_defaults_are_the_papers():
    """Appendix Table 4 and section 7.3: what a run without a recipe's overrides trains with."""
    t = TrainConfig()
    assert (t.hidden, t.layers, t.lr, t.weight_decay, t.c1, t.c2) == (64, 2, 5e-3, 5e-3, 3.0, 1.0)
    a = AugmentConfig()
    assert (a.state_sigma, a.param_sigma) == (0.01, 0.03)  # 1 cm on state features, 3 cm on parameters
    assert (C.TEST_FRACTION, C.EARLY_STOP_FRACTION) == (0.15, 0.05)  # held out for testing; of the augmented set
