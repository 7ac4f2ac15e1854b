"""Recipes: one TOML file that sizes every stage of a reproduction (datasets/small.toml, paper.toml).

A recipe may start from another: `extends = "paper-rounds"` (a built-in name, or a TOML file's path,
relative to the extending file) takes that recipe's values, then this file's on top. Tables merge key
by key ([train], [rounds], a `methods` or `episodes` table by task); any other value (a list, a
string, a number) replaces the base's. `name` is never inherited: it is this file's, or its stem.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import tomllib
from dataclasses import asdict, replace
from pathlib import Path
from typing import Annotated, Union

from pydantic import Field, TypeAdapter, ValidationError, field_validator, model_validator

from pipeline.augment.config import AugmentConfig
from pipeline.runs.schemas import EpisodeCount, TrialCount
from pipeline.train.config import TrainConfig
from planner import constants as C
from planner.domain import PlannerSettings
from planner.errors import UserError
from planner.methods import LEARNED, UniqueMethods, check_methods
from planner.schema import AtLeastOne, Bool, ExploreRule, Int, Number, Seed, Str, TaskName, config, schema_error

DATASETS_DIR = Path(__file__).resolve().parents[1] / "datasets"
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")  # a folder name: no '/', no '..', no hidden one
COLLECT_METHODS = ("simulator-only", "analytical-only", "random-model")


class RecipeError(UserError):
    """A recipe that is missing or malformed."""


def _rotation(value, required: str | None = None):
    """A rotation of planning modes: one list for every task, or a table of lists by task; each list
    must hold `required` when given. A refusal is a ValueError naming what is wrong (the field's
    validator: pydantic names the key)."""
    if isinstance(value, dict):
        if not value:
            raise ValueError("an empty table; give a list of planning modes, or a table of lists by task")
        bad = set(value) - set(C.TASKS)
        if bad:
            raise ValueError(f"unknown tasks {sorted(bad)}")
        return {t: _task_rotation(m, t, required) for t, m in value.items()}
    return _task_rotation(value, None, required)


def _task_rotation(value, task: str | None, required: str | None) -> tuple[str, ...]:
    methods = check_methods(value, task)
    if required is not None and required not in methods:
        raise ValueError(f"{task + ': ' if task else ''}must include {required!r}, who plans the later rounds; "
                         f"got {list(methods)}")
    return methods


def _rotation_for(value, task: str, default: tuple[str, ...]) -> tuple[str, ...]:
    return value.get(task, default) if isinstance(value, dict) else value


Rotation = Union[tuple[str, ...], dict[str, tuple[str, ...]]]  # checked by _rotation


@config
class CollectConfig:
    episodes: Annotated[dict[TaskName, EpisodeCount], Field(min_length=1)] = \
        dataclasses.field(default_factory=lambda: {t: 4 for t in C.TASKS})  # per task, e.g. { rod-in-box = 8 }
    # rotation of planning modes, one list for every task or a table of lists by task;
    # "ours" joins it when MDEs are given
    methods: Rotation = COLLECT_METHODS
    planner: PlannerSettings = PlannerSettings()
    sim_workers: AtLeastOne = 1  # processes for each plan's simulator predictions (planner.models.sim_pool)

    @field_validator("methods", mode="before")
    @classmethod
    def _methods(cls, v):
        return _rotation(v)

    def methods_for(self, task: str) -> tuple[str, ...]:
        return _rotation_for(self.methods, task, COLLECT_METHODS)


@config
class EvalConfig:
    trials: TrialCount = 10
    methods: UniqueMethods = C.METHODS
    planner: PlannerSettings = PlannerSettings()
    sim_workers: AtLeastOne = 1  # as collect.sim_workers: the same plans, faster


MAX_COMMITTEE = 32  # MDE sets trained after each round; the built-in committee recipes use 3


@config
class RoundsConfig:
    """Collection in rounds (pipeline.rounds); one round is one-shot collection."""

    rounds: AtLeastOne = 1
    # exploring episodes trust a model up to (1 + band) x dmax
    explore_band: Annotated[Number, Field(ge=0, le=10)] = 0.5
    # "widen": exploring episodes trust a model below (1 + band) x dmax; "boundary": only within
    # [(1 - band), (1 + band)) x dmax, so their fast queues plan through the uncertain transitions;
    # "disagreement": only where the round's committee of MDE sets disagrees (no band)
    explore: ExploreRule = "widen"
    # MDE sets trained after each round on the same episodes, with training seeds seed, seed + 1, ...:
    # the first is the round's MDEs, the rest join them in the committee of "disagreement"
    committee: Annotated[Int, Field(ge=1, le=MAX_COMMITTEE)] = 1
    # planning modes in rotation in rounds k >= 1, one list for every task or a table by task: ours
    # (with round k-1's MDEs; every other ours episode explores) and any baselines kept beside it,
    # whose failures label where a cheap model is wrong (one-shot collection learns its boundaries
    # from those)
    methods: Rotation = (LEARNED,)
    one_shot: Bool = False  # also collect the same budgets in one shot, for comparison

    @field_validator("methods", mode="before")
    @classmethod
    def _methods(cls, v):
        return _rotation(v, required=LEARNED)

    @model_validator(mode="after")
    def _committee_for_disagreement(self):
        if (self.explore == C.DISAGREEMENT) != (self.committee > 1):
            raise ValueError(f"explore = \"{C.DISAGREEMENT}\" needs committee >= 2 and only it uses a committee; "
                             f"got explore {self.explore!r} with committee {self.committee}")
        return self

    def methods_for(self, task: str) -> tuple[str, ...]:
        return _rotation_for(self.methods, task, (LEARNED,))


@config
class Recipe:
    name: Str
    seed: Seed = 0
    collect: CollectConfig = CollectConfig()
    augment: AugmentConfig = AugmentConfig()  # its seed is the recipe's (see `augment_config`)
    train: TrainConfig = TrainConfig()
    eval: EvalConfig = EvalConfig()
    rounds: RoundsConfig = RoundsConfig()
    source: Str = ""  # where it was read from

    @field_validator("name")
    @classmethod
    def _folder_name(cls, v: str) -> str:
        if not NAME_PATTERN.fullmatch(v):
            raise ValueError("must be letters, digits, '.', '_' or '-', not starting with '.' (it names the output "
                             "folder out/<name>; a recipe file's name is its stem unless it sets name = \"...\")")
        return v

    def augment_config(self) -> AugmentConfig:
        return replace(self.augment, seed=self.seed)

    def train_config(self) -> TrainConfig:
        return replace(self.train, seed=self.seed)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("source")
        return d

    def digest(self) -> str:
        """Identifies what the recipe makes (its name and source path do not count)."""
        d = self.to_dict()
        d.pop("name")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


SEEDED = ("augment", "train")  # sections whose config has a seed: the recipe's top-level seed


def parse_recipe(raw: dict, source: str) -> Recipe:
    """The recipe a TOML file's values (`extends` applied) declare, checked by Recipe's schema."""
    for key in SEEDED:
        if isinstance(raw.get(key), dict) and "seed" in raw[key]:
            raise RecipeError(f"{source} [{key}]: no seed here; the recipe's top-level seed seeds every stage")
    if "source" in raw:  # the file's own path, never a value of it
        raise _unknown_key(source, ("source",))
    try:
        return TypeAdapter(Recipe).validate_python({"name": Path(source).stem, **raw, "source": source})
    except ValidationError as e:
        first = e.errors()[0]
        if first["type"] == "unexpected_keyword_argument":
            raise _unknown_key(source, first["loc"]) from None
        raise RecipeError(str(schema_error(e, source, "fix the recipe"))) from None


def _unknown_key(source: str, loc: tuple) -> RecipeError:
    """The error of a key no section declares: the keys that section has."""
    section = Recipe
    for part in loc[:-1]:
        section = section.__pydantic_fields__[part].annotation  # a section's declared config dataclass
    keys = [name for name in section.__pydantic_fields__ if name != "source"
            and not (name == "seed" and loc[0] in SEEDED)]
    where = f" [{'.'.join(map(str, loc[:-1]))}]" if len(loc) > 1 else ""
    return RecipeError(f"{source}{where}: unknown key {loc[-1]!r}; the keys here are {', '.join(keys)}")


def builtin_recipes() -> list[str]:
    """The names of the built-in recipes: datasets/<name>.toml."""
    return sorted(p.stem for p in DATASETS_DIR.glob("*.toml"))


MAX_EXTENDS = 16  # far above any real chain of recipes; a longer one is a mistake


def _recipe_path(spec: str | Path, folder: Path, where: str) -> Path:
    """The file a recipe spec names: a path (relative to `folder`), else a built-in recipe's name."""
    path, builtin = folder / spec, DATASETS_DIR / f"{spec}.toml"
    # a built-in name stays the built-in when a folder of that name is here (`cd out; pipe reproduce`)
    if not path.suffix and not path.is_file() and (builtin.is_file() or not path.exists()):
        path = builtin
    if path.is_dir():
        raise RecipeError(f"{where}{spec!r} is a folder: give a TOML file or one of: {', '.join(builtin_recipes())}")
    if not path.is_file():
        raise RecipeError(f"{where}{spec!r} not found: give a TOML file or one of: {', '.join(builtin_recipes())}")
    return path.resolve()


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))  # a BOM some editors write is no statement
    except (ValueError, RecursionError) as e:  # TOMLDecodeError, UnicodeDecodeError, an int of > 4300 digits
        raise RecipeError(f"recipe {path}: not valid TOML ({type(e).__name__}: {' '.join(str(e).split())[:120]})") from None


def merged(base: dict, top: dict) -> dict:
    """`top` over `base`: tables merge key by key, any other value replaces."""
    out = dict(base)
    for key, value in top.items():
        out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _resolved(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    """A recipe file's values with its `extends` chain applied; `name` stays this file's own."""
    if path in seen:
        raise RecipeError(f"recipe {path}: extends itself through {' -> '.join(p.name for p in (*seen, path))}")
    if len(seen) >= MAX_EXTENDS:
        raise RecipeError(f"recipe {path}: more than {MAX_EXTENDS} recipes in its extends chain")
    raw = _read_toml(path)
    base_spec = raw.pop("extends", None)
    raw.setdefault("name", path.stem)
    if base_spec is None:
        return raw
    if not isinstance(base_spec, str) or not base_spec:
        raise RecipeError(f"recipe {path}: extends must be a recipe's name or a TOML file's path, got {base_spec!r}")
    base = _resolved(_recipe_path(base_spec, path.parent, f"recipe {path}: extends "), (*seen, path))
    base.pop("name")
    return merged(base, raw)


def load_recipe(spec: str | Path) -> Recipe:
    """A built-in recipe by name (`builtin_recipes()`) or a TOML file, with its `extends` applied."""
    path = _recipe_path(spec, Path.cwd(), "recipe ")
    return parse_recipe(_resolved(path), str(path))
