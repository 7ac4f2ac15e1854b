"""What a transition must hold for augment to learn from it: a known skill with its parameters, a
state, and per known model one prediction with a finite non-negative deviation. Augment refuses the
first problem (pipeline/augment/source.py) and doctor reports each (pipeline/runs/checker.py), so
"doctor ok" means augment accepts the episode."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from planner.constants import MODELS, SKILL_PARAMS, SKILLS
from planner.records import Transition
from planner.state import STATE_DIM


def _values(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).reshape(-1)


def transition_problems(t: Transition) -> Iterator[str]:
    """Every reason augment would refuse transition `t`, in the order augment checks them."""
    if t.skill not in SKILLS:
        yield f"unknown skill {t.skill!r}"
        return
    state, params = _values(t.state_before), _values(t.params)
    if state.shape != (STATE_DIM,):
        yield f"state has {state.shape[0]} values, expected {STATE_DIM}"
    if params.shape != (len(SKILL_PARAMS[t.skill]),):
        yield f"{t.skill} needs {len(SKILL_PARAMS[t.skill])} parameters, got {params.shape[0]}"
    if not (np.all(np.isfinite(state)) and np.all(np.isfinite(params))):
        yield "non-finite state or parameters (NaN/inf); fix or drop the episode"
    seen: set[str] = set()
    for p in t.predictions:
        if p.model not in MODELS:
            yield f"unknown model {p.model!r}"
            continue
        if p.model in seen:
            yield f"two predictions of {p.model}"
        seen.add(p.model)
        d = float(p.deviation)
        if not np.isfinite(d) or d < 0:
            yield f"deviation of {p.model} is {d!r} (must be a finite, non-negative number of metres)"
        pred, after = _values(p.predicted), _values(t.state_after)
        if pred.shape != (STATE_DIM,) or after.shape != (STATE_DIM,) or not (
                np.all(np.isfinite(pred)) and np.all(np.isfinite(after))):
            yield (f"predicted or observed next state of {p.model} is not {STATE_DIM} finite values; "
                   "fix or drop the episode")
