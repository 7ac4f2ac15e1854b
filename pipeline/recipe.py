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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from pipeline.augment.config import AugmentConfig
from pipeline.runs.schemas import MAX_EPISODE, MAX_TRIALS
from pipeline.train.config import TrainConfig
from planner import constants as C
from planner.schema import is_count, is_number
from planner.domain import PlannerSettings
from planner.errors import UserError
from planner.methods import LEARNED, check_methods

DATASETS_DIR = Path(__file__).resolve().parents[1] / "datasets"
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")  # a folder name: no '/', no '..', no hidden one
COLLECT_METHODS = ("simulator-only", "analytical-only", "random-model")


class RecipeError(UserError):
    """A recipe that is missing or malformed."""


def _methods(value, where: str, unique: bool = False) -> tuple[str, ...]:
    try:
        return check_methods(value, where, unique)
    except UserError as e:
        raise RecipeError(str(e)) from None


def _rotation(value, key: str, required: str | None = None):
    """A rotation of planning modes: one list for every task, or a table of lists by task; each list
    must hold `required` when given."""
    if isinstance(value, dict):
        if not value:
            raise RecipeError(f"{key}: an empty table; give a list of planning modes, or a table of lists by task")
        bad = set(value) - set(C.TASKS)
        if bad:
            raise RecipeError(f"{key}: unknown tasks {sorted(bad)}")
        return {t: _rotation(m, f"{key}.{t}", required) for t, m in value.items()}
    methods = _methods(value, key)
    if required is not None and required not in methods:
        raise RecipeError(f"{key} must include {required!r}, who plans the later rounds; got {list(methods)}")
    return methods


def _rotation_for(value, task: str, default: tuple[str, ...]) -> tuple[str, ...]:
    return value.get(task, default) if isinstance(value, dict) else value


@dataclass(frozen=True)
class CollectConfig:
    episodes: dict[str, int] = field(default_factory=lambda: {t: 4 for t in C.TASKS})
    # rotation of planning modes, one list for every task or a table of lists by task;
    # "ours" joins it when MDEs are given
    methods: tuple[str, ...] | dict[str, tuple[str, ...]] = COLLECT_METHODS
    planner: PlannerSettings = PlannerSettings()
    sim_workers: int = 1  # processes for each plan's simulator predictions (planner.models.sim_pool)

    def __post_init__(self) -> None:
        if not isinstance(self.episodes, dict) or not self.episodes:
            raise RecipeError(f"collect.episodes must be a table of episodes per task, e.g. "
                              f"{{ rod-in-box = 8 }}, got {self.episodes!r}")
        for t, n in self.episodes.items():
            if t not in C.TASKS:
                raise RecipeError(f"collect.episodes: unknown task {t!r}; choose from {', '.join(C.TASKS)}")
            if not is_count(n, 1, MAX_EPISODE):
                raise RecipeError(f"collect.episodes.{t} must be an integer in [1, {MAX_EPISODE}], got {n!r}")
        object.__setattr__(self, "methods", _rotation(self.methods, "collect.methods"))
        if not is_count(self.sim_workers, 1):
            raise RecipeError(f"collect.sim_workers must be an integer >= 1, got {self.sim_workers!r}")

    def methods_for(self, task: str) -> tuple[str, ...]:
        return _rotation_for(self.methods, task, COLLECT_METHODS)


@dataclass(frozen=True)
class EvalConfig:
    trials: int = 10
    methods: tuple[str, ...] = C.METHODS
    planner: PlannerSettings = PlannerSettings()
    sim_workers: int = 1  # as collect.sim_workers: the same plans, faster

    def __post_init__(self) -> None:
        if not is_count(self.trials, 1, MAX_TRIALS):
            raise RecipeError(f"eval.trials must be an integer in [1, {MAX_TRIALS}], got {self.trials!r}")
        object.__setattr__(self, "methods", _methods(self.methods, "eval.methods", unique=True))
        if not is_count(self.sim_workers, 1):
            raise RecipeError(f"eval.sim_workers must be an integer >= 1, got {self.sim_workers!r}")


MAX_COMMITTEE = 32  # MDE sets trained after each round; the built-in committee recipes use 3


@dataclass(frozen=True)
class RoundsConfig:
    """Collection in rounds (pipeline.rounds); one round is one-shot collection."""

    rounds: int = 1
    explore_band: float = 0.5  # exploring episodes trust a model up to (1 + band) x dmax
    # "widen": exploring episodes trust a model below (1 + band) x dmax; "boundary": only within
    # [(1 - band), (1 + band)) x dmax, so their fast queues plan through the uncertain transitions;
    # "disagreement": only where the round's committee of MDE sets disagrees (no band)
    explore: str = "widen"
    # MDE sets trained after each round on the same episodes, with training seeds seed, seed + 1, ...:
    # the first is the round's MDEs, the rest join them in the committee of "disagreement"
    committee: int = 1
    # planning modes in rotation in rounds k >= 1, one list for every task or a table by task: ours
    # (with round k-1's MDEs; every other ours episode explores) and any baselines kept beside it,
    # whose failures label where a cheap model is wrong (one-shot collection learns its boundaries
    # from those)
    methods: tuple[str, ...] | dict[str, tuple[str, ...]] = (LEARNED,)
    one_shot: bool = False  # also collect the same budgets in one shot, for comparison

    def __post_init__(self) -> None:
        if not is_count(self.rounds, 1):
            raise RecipeError(f"rounds.rounds must be an integer >= 1, got {self.rounds!r}")
        if not is_number(self.explore_band, 0, 10):
            raise RecipeError(f"rounds.explore_band must be a number in [0, 10], got {self.explore_band!r}")
        if self.explore not in C.EXPLORE_RULES:
            raise RecipeError(f"rounds.explore must be one of {', '.join(C.EXPLORE_RULES)}, got {self.explore!r}")
        if not is_count(self.committee, 1, MAX_COMMITTEE):
            raise RecipeError(f"rounds.committee must be an integer in [1, {MAX_COMMITTEE}], got {self.committee!r}")
        if (self.explore == C.DISAGREEMENT) != (self.committee > 1):
            raise RecipeError(f"rounds.explore = \"{C.DISAGREEMENT}\" needs rounds.committee >= 2 and only it uses a "
                              f"committee; got explore {self.explore!r} with committee {self.committee}")
        object.__setattr__(self, "methods", _rotation(self.methods, "rounds.methods", required=LEARNED))
        if not isinstance(self.one_shot, bool):
            raise RecipeError(f"rounds.one_shot must be true or false, got {self.one_shot!r}")

    def methods_for(self, task: str) -> tuple[str, ...]:
        return _rotation_for(self.methods, task, (LEARNED,))


@dataclass(frozen=True)
class Recipe:
    name: str
    seed: int = 0
    collect: CollectConfig = CollectConfig()
    augment: AugmentConfig = AugmentConfig()  # its seed is the recipe's (see `augment_config`)
    train: TrainConfig = TrainConfig()
    eval: EvalConfig = EvalConfig()
    rounds: RoundsConfig = RoundsConfig()
    source: str = ""  # where it was read from

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.fullmatch(self.name):
            raise RecipeError(f"name must be letters, digits, '.', '_' or '-', not starting with '.' (it names "
                              f"the output folder out/<name>; a recipe file's name is its stem unless it sets "
                              f"name = \"...\"), got {self.name!r}")
        if not is_count(self.seed):
            raise RecipeError(f"seed must be an integer >= 0, got {self.seed!r}")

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


def _section(raw: dict, key: str, where: str) -> dict:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise RecipeError(f"{where}: [{key}] must be a table")
    return value


def _build(cls, raw: dict, where: str, *, no_seed: bool = False):
    if not isinstance(raw, dict):
        raise RecipeError(f"{where}: must be a table of keys, got {raw!r}")
    if no_seed and "seed" in raw:
        raise RecipeError(f"{where}: no seed here; the recipe's top-level seed seeds every stage")
    keys = [f.name for f in dataclasses.fields(cls) if f.init and not (no_seed and f.name == "seed")]
    unknown = sorted(set(raw) - set(keys))
    if unknown:
        raise RecipeError(f"{where}: unknown key {unknown[0]!r}; the keys here are {', '.join(keys)}")
    try:
        return cls(**raw)
    except TypeError as e:
        raise RecipeError(f"{where}: {e}") from None
    except UserError as e:
        raise RecipeError(f"{where}: {e}") from None


def parse_recipe(raw: dict, source: str) -> Recipe:
    known = {"name", "seed", "collect", "augment", "train", "eval", "rounds"}
    unknown = set(raw) - known
    if unknown:
        raise RecipeError(f"{source}: unknown keys {sorted(unknown)}; expected {sorted(known)}")
    col = dict(_section(raw, "collect", source))
    if "planner" in col:
        col["planner"] = _build(PlannerSettings, col["planner"], f"{source} [collect.planner]")
    ev = dict(_section(raw, "eval", source))
    if "planner" in ev:
        ev["planner"] = _build(PlannerSettings, ev["planner"], f"{source} [eval.planner]")
    return _build(Recipe, dict(
        name=raw.get("name", Path(source).stem),
        seed=raw.get("seed", 0),
        collect=_build(CollectConfig, col, f"{source} [collect]"),
        augment=_build(AugmentConfig, _section(raw, "augment", source), f"{source} [augment]", no_seed=True),
        train=_build(TrainConfig, _section(raw, "train", source), f"{source} [train]", no_seed=True),
        eval=_build(EvalConfig, ev, f"{source} [eval]"),
        rounds=_build(RoundsConfig, _section(raw, "rounds", source), f"{source} [rounds]"),
        source=source,
    ), source)


def builtin_recipes() -> list[str]:
    """The names of the built-in recipes: datasets/<name>.toml."""
    return sorted(p.stem for p in DATASETS_DIR.glob("*.toml"))


MAX_EXTENDS = 16  # far above any real chain of recipes; a longer one is a mistake


def _recipe_path(spec: str | Path, folder: Path, where: str) -> Path:
    """The file a recipe spec names: a path (relative to `folder`), else a built-in recipe's name."""
    path = folder / spec
    if not path.suffix and not path.exists():
        path = DATASETS_DIR / f"{spec}.toml"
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
