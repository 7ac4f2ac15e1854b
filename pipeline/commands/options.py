"""The options every command shares, checked at parsing: a bad value is one line and exit 2 before
any work starts (click's range check or the callback below raises a usage error, which
`pipeline.cli.main` prints as one line).

- `seed`: an integer >= 0 (seeds feed numpy's SeedSequence, which takes no negative entropy);
  `stage_seed`, a stage's, defaults to its recipe's seed (`seed_of`); `recipe_seed` and `recipe_trials`, a
  whole loop's, replace its recipe's (`whole_loop_recipe`).
- `count`: an integer >= 1 by default (episodes, trials, workers, epochs) or >= 0 (patience, noise);
  `recipe_count`, a stage's budget, defaults to its recipe's.
- `overrides`: a config with the options that were given; the defaults live in the config classes.
- `recipe`: a built-in recipe's name or a TOML file; its help lists the built-in ones.
- `sim_workers`: an integer >= 1, the simulator processes of each plan (planner.models.sim_pool).
- `out_dir`: a directory the command may write: an existing directory, or a new one whose nearest
  existing parent is a writable directory; never an existing file, nor another stage's directory.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, TypeVar

import typer
from pydantic import ValidationError

from pipeline.atomic import nearest_existing, writable
from planner.errors import UserError
from planner.schema import option_refusal

T = TypeVar("T")


def seed(default: Any, help: str) -> Any:
    return typer.Option(default, "--seed", min=0, help=help)


def stage_seed(help: str) -> Any:
    """--seed of a stage that also reads --recipe: not given, it is the recipe's (see `seed_of`)."""
    return seed(None, f"{help} Default: the --recipe's seed (the one `pipe reproduce` gives this stage), else 0.")


def seed_of(given: int | None, recipe: Any) -> int:
    """A stage's seed: --seed when given, else the recipe's base seed, which `pipe reproduce` gives every
    stage (so a stage run by hand on a recipe makes what reproduce makes), else 0."""
    if given is not None:
        return given
    return recipe.seed if recipe is not None else 0


def recipe_seed() -> Any:
    """--seed of a command that runs a whole recipe (reproduce, learning-curve): not given, the recipe's."""
    return seed(None, "The recipe's base seed in place of its own (it seeds every stage: collection, "
                      "augmentation, training and the evaluations), so one recipe gives a sweep of collection "
                      "seeds. Given, the default output directory's name ends in -seed<SEED>.")


def recipe_trials() -> Any:
    """--trials of a command that runs a whole recipe: not given, the recipe's eval.trials."""
    return count(None, "--trials", help="Held-out trials per method and task of every evaluation the recipe "
                                        "runs, in place of its eval.trials.")


def whole_loop_recipe(recipe: Any, seed: int | None, trials: int | None) -> tuple[Any, str]:
    """The recipe with the --seed and --trials given, and the suffix of its default output directory: a
    seed sweep's runs do not meet the recipe's own run, which a rerun would refuse as another seed."""
    if trials is not None:
        recipe = replace(recipe, eval=replace(recipe.eval, trials=trials))
    if seed is None:
        return recipe, ""
    return replace(recipe, seed=seed), f"-seed{seed}"


def recipe_count(given: int | None, recipe: Any, option: str, what: str, value: Callable[[Any], int | None]) -> int:
    """A stage's budget (episodes, trials): the option when given, else the recipe's (`value` of it, None
    when the recipe does not set it: `what` says where it would), which `pipe reproduce` gives this stage."""
    if given is not None:
        return given
    if recipe is None or (found := value(recipe)) is None:
        raise UserError(f"{option}: give it, or a --recipe whose {what} sets it"
                        + (f" (recipe {recipe.name} does not)" if recipe is not None else ""))
    return found


def count(default: Any, name: str, help: str, minimum: int = 1) -> Any:
    return typer.Option(default, name, min=minimum, help=help)


SIM_WORKERS_HELP = ("Workers for each plan's simulator predictions (the candidates of one expansion run at once): "
                    "the same plans, faster.")


def recipe(default: str | None, uses: str) -> Any:
    """--recipe: a built-in recipe's name or a TOML file (checked when loaded: pipeline.recipe)."""
    from pipeline.recipe import builtin_recipes

    return typer.Option(default, "--recipe", help=f"A built-in recipe ({', '.join(builtin_recipes())}) or a "
                        f"recipe TOML file: {uses}")


def sim_workers(default: Any, where: str) -> Any:
    """--sim-workers: SIM_WORKERS_HELP, then where the workers run and what bounds them (`where`)."""
    return typer.Option(default, "--sim-workers", min=1, help=f"{SIM_WORKERS_HELP} {where}")


# where the workers of the commands that run many plans (collect, eval) run: with --workers and --executor
MANY_PLANS_SIM_WORKERS = ("Local processes: keep --workers x --sim-workers at most the number of cores. With "
                          "--executor ray they are Ray actors, and at most cluster CPUs // --sim-workers jobs "
                          "run at once (default: the recipe's, else 1).")


NAME_MAX = 255  # bytes in one name of a path, on Linux, macOS and Windows file systems alike


def check_out_dir(value: Path | None, kind: str | None = None) -> Path | None:
    """`value` unchanged when it is (or can become) a writable directory, and, given the `kind` a stage
    writes (pipeline.runs.kinds), holds no other stage's files; a usage error otherwise."""
    if value is None:
        return None
    path = Path(value)
    longest = max((len(os.fsencode(part)) for part in path.parts), default=0)
    if longest > NAME_MAX:
        raise typer.BadParameter(f"{path} has a name of {longest} bytes, more than file systems allow "
                                 f"({NAME_MAX}); choose a shorter --out")
    if Path(os.path.abspath(path)) == Path.cwd():  # also what an empty --out "" becomes
        raise typer.BadParameter(f"{str(value) or '(empty)'} is the current directory; give a directory of "
                                 "the stage's own, e.g. --out out/NAME")
    if path.is_symlink() and not path.exists():
        raise typer.BadParameter(f"{path} is a symbolic link to nothing (or to itself); remove it or choose "
                                 "another --out")
    if path.exists() and not path.is_dir():
        raise typer.BadParameter(f"{path} is a file, not a directory; choose another --out")
    if kind is not None and path.is_dir():
        from pipeline.runs.kinds import out_refusal

        refusal = out_refusal(path, kind)
        if refusal is not None:
            raise typer.BadParameter(refusal)
    existing = nearest_existing(path)
    if not existing.is_dir():
        raise typer.BadParameter(f"{path} lies under {existing}, which is a file; choose another --out")
    if not writable(existing):
        raise typer.BadParameter(f"{existing} is not writable; choose another --out or fix its permissions")
    return value


def out_dir(default: Any, help: str, kind: str | None = None) -> Any:
    """--out: a writable directory; with `kind` (run, dataset, MDE, evaluation, reproduction), not another
    stage's."""
    return typer.Option(default, "--out", callback=lambda value: check_out_dir(value, kind), help=help)


TIMEOUT_FLAG = {"timeout_s": "--timeout"}  # PlannerSettings.timeout_s, as plan and eval name it


def overrides(config: T, flags: dict[str, str] | None = None, **given: Any) -> T:
    """`config` with the options the user gave; None means "not given", so 0 and "" are kept. The
    config's schema checks them: a refusal is one line naming the option (`flags` maps a field to its
    option when the option is not --<field>, e.g. {"timeout_s": "--timeout"})."""
    try:
        return replace(config, **{k: v for k, v in given.items() if v is not None})
    except ValidationError as e:
        raise UserError(option_refusal(e, flags)) from None
