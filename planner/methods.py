"""What each planning method is: its queues, its models, whether it uses learned preconditions.

The one place a method name is defined and checked; the search, the planning glue, collection and
evaluation ask `method_spec` instead of comparing names.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Literal, TypeVar

from pydantic import AfterValidator, BeforeValidator

from planner.constants import METHODS
from planner.errors import UserError

T = TypeVar("T")

# the method that plans with learned MDEs and joins collection's rotation when they are given
LEARNED = "ours"


@dataclass(frozen=True)
class MethodSpec:
    """How a planning method uses the queues and the models."""

    name: str
    multi_queue: bool  # one cheap queue per model besides the anchor (else the anchor alone)
    use_preconditions: bool  # needs MDEs; else every precondition counts as true and is never called
    models: Literal["all", "simulator", "fastest"]  # which of the task's models (slowest first) take part
    choice: Literal["fastest-valid", "random"]  # model per action under full expansion

    def select(self, models: Sequence[T]) -> list[T]:
        """This method's models out of a task's, given slowest (the simulator) first."""
        return {"all": list(models), "simulator": [models[0]], "fastest": [models[-1]]}[self.models]


_SPECS = {
    s.name: s
    for s in (
        MethodSpec("ours", True, True, "all", "fastest-valid"),
        MethodSpec("one-queue", False, True, "all", "fastest-valid"),
        MethodSpec("simulator-only", False, False, "simulator", "fastest-valid"),
        # "Fastest that applies to the skill", simplified to the highest-index model, as the
        # paper's analytical baselines use one model each.
        MethodSpec("analytical-only", False, False, "fastest", "fastest-valid"),
        MethodSpec("random-model", False, False, "all", "random"),
    )
}
assert tuple(_SPECS) == METHODS and LEARNED in _SPECS


class MethodError(UserError):
    """A planning method name that does not exist."""


def method_spec(name: str) -> MethodSpec:
    try:
        return _SPECS[name]
    except (KeyError, TypeError):
        raise MethodError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}") from None


def needing_mdes(names: Sequence[str]) -> list[str]:
    """The methods among `names` that plan with learned preconditions, and so need MDEs."""
    return [n for n in names if method_spec(n).use_preconditions]


def check_methods(names: Sequence[str], where: str | None = "methods", unique: bool = False) -> tuple[str, ...]:
    """A non-empty list of known method names, as a tuple; `where` names the option or recipe key (None:
    the caller's error names it). `unique` for the methods an evaluation compares (a rotation may
    repeat one to weight it)."""
    at = f"{where}: " if where else ""
    if isinstance(names, str) or not isinstance(names, Sequence):  # a string would be read letter by letter
        raise MethodError(f"{at}give a list of methods, e.g. [{names!r}], not {type(names).__name__} {names!r}")
    names = tuple(names)
    if not names:
        raise MethodError(f"{at}no methods given; choose from {', '.join(METHODS)}")
    for n in names:
        try:
            method_spec(n)
        except MethodError as e:
            raise MethodError(f"{at}{e}") from None
    twice = sorted({n for n in names if names.count(n) > 1})
    if unique and twice:  # each trial of that method would run twice
        raise MethodError(f"{at}{twice[0]!r} is given more than once")
    return names


# Declared method lists of configs and requests (a refusal, a MethodError, is a ValueError that pydantic
# names the field of): a rotation may repeat a method to weight it, an evaluation runs each once.
MethodName = Annotated[str, AfterValidator(lambda v: method_spec(v).name)]
Methods = Annotated[tuple[str, ...], BeforeValidator(lambda v: check_methods(v, None))]
UniqueMethods = Annotated[tuple[str, ...], BeforeValidator(lambda v: check_methods(v, None, unique=True))]
