"""`pipe reproduce`: collect, augment, train and eval for both tasks on a recipe, each stage resumable."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import atomic
from pipeline.augment.runs import load_runs
from pipeline.augment.source import EpisodeTransitions
from pipeline.augment.tables import build_tables
from pipeline.collect.runner import CollectRequest, CollectSummary, collect
from pipeline.evaluate.runner import EvalRequest, evaluate
from pipeline.recipe import Recipe
from pipeline.reporting import SILENT, Reporter
from pipeline.runs.schemas import RECIPE_FILE, RecipeRecord, validate
from pipeline.runs.settings import first_difference, flat
from pipeline.sole_writer import sole_writer
from pipeline.train.trainer import train_all
from planner.constants import SCHEMA_VERSION, TASK_SKILLS, TASKS
from planner.errors import UserError
from planner.schema import read_json_file


@dataclass
class ReproduceLayout:
    root: Path

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    def run(self, task: str) -> Path:
        return self.runs / task

    @property
    def data(self) -> Path:
        return self.root / "data"

    @property
    def mdes(self) -> Path:
        return self.root / "mdes"

    @property
    def eval(self) -> Path:
        return self.root / "eval"


@dataclass
class ReproduceResult:
    layout: ReproduceLayout
    collected: dict[str, CollectSummary] = field(default_factory=dict)
    dataset: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict)
    stage_seconds: dict[str, float] = field(default_factory=dict)


def collect_stage(recipe: Recipe, lay: ReproduceLayout, *, workers: int = 1, progress: Reporter = SILENT,
                  say=lambda msg: None) -> dict[str, CollectSummary]:
    out = {}
    for task in recipe_tasks(recipe):
        say(f"collect {task}: {recipe.collect.episodes[task]} episodes")
        req = CollectRequest(run_dir=lay.run(task), task=task, episodes=recipe.collect.episodes[task],
                             seed=recipe.seed, workers=workers, config=recipe.collect, recipe_name=recipe.name,
                             sim_workers=recipe.collect.sim_workers)
        out[task] = collect(req, progress=progress)
        if not out[task].new:  # a rerun: the episodes were verified, none collected again
            say(f"collect {task}: all {req.episodes} collected earlier")
    return out


def augment_stage(recipe: Recipe, run_dirs: list[Path], data: Path,
                  keep: Callable[[EpisodeTransitions], bool] | None = None,
                  pinned: dict[str, str] | None = None) -> dict:
    """Tables from the runs' episodes (those `keep` accepts), labelled with the recipe's deviation;
    `pinned` episodes keep their splits."""
    sources = [e for e in load_runs(run_dirs) if keep is None or keep(e)]
    dataset = build_tables(sources, data, recipe.augment_config(), pinned=pinned)
    require_every_skill(recipe, dataset, sources, data)
    return dataset


def require_every_skill(recipe: Recipe, dataset: dict, sources: list[EpisodeTransitions], data: Path) -> None:
    """Each of the recipe's tasks has rows of every skill it plans with: MDEs trained without a task's
    rows of a skill cannot plan that task (its evaluation and the next round's collection would refuse
    them), so the loop stops before training, naming what its episodes never executed (a small budget
    whose plans were all not found, say)."""
    for task in recipe_tasks(recipe):
        have = {p["skill"] for p in dataset["pairs"].values() if task in p["tasks"]}
        if missing := [s for s in TASK_SKILLS[task] if s not in have]:
            n = sum(e.task == task for e in sources)
            never = missing[0] if len(missing) == 1 else f"{', '.join(missing[:-1])} or {missing[-1]}"
            raise UserError(f"{data}: the {n} {task} episodes its tables hold executed no {never}"
                            f" (`pipe inspect` of their runs shows their plans), and MDEs without those rows cannot"
                            f" plan {task}; collect more {task} episodes per stage (collect.episodes, or fewer "
                            f"rounds or a larger fraction of them) into another --out")


def train_stage(recipe: Recipe, data: Path, mdes: Path) -> dict:
    return train_all(data, mdes, seed=recipe.seed, config=recipe.train_config())


def eval_stage(recipe: Recipe, mdes: Path, out: Path, *, methods: tuple[str, ...] | None = None, workers: int = 1,
               progress: Reporter = SILENT, say=lambda msg: None) -> dict:
    results: dict = {}
    methods = methods or recipe.eval.methods
    for task in recipe_tasks(recipe):
        say(f"eval {task}: {recipe.eval.trials} trials x {len(methods)} methods")
        req = EvalRequest(task=task, mdes_dir=mdes, trials=recipe.eval.trials, out=out, methods=methods,
                          seed=recipe.seed, workers=workers, planner=recipe.eval.planner,
                          sim_workers=recipe.eval.sim_workers)
        results = evaluate(req, progress=progress)
    return results


def recipe_tasks(recipe: Recipe) -> list[str]:
    return [t for t in TASKS if t in recipe.collect.episodes]


def output_identity(recipe: Recipe, rounds: int) -> dict:
    """What decides the files of a reproduction made with `recipe` in `rounds` rounds: every setting but
    the recipe's name, the simulator worker counts (their predictions are the in-process model's bit for
    bit) and whether the one-shot comparison is also made (it has folders of its own)."""
    d = recipe.to_dict()
    d.pop("name")
    for stage in ("collect", "eval"):
        d[stage].pop("sim_workers")
    d["rounds"].pop("one_shot")
    d["rounds"]["rounds"] = rounds
    return json.loads(json.dumps(d))  # as the file holds it: lists, not tuples


def claim_output(out: Path, recipe: Recipe, rounds: int = 1) -> None:
    """OUT/recipe.json records what the output is made with; a rerun with other settings is refused
    before any stage runs, naming the first setting that differs (else each stage would keep what it
    finds: episodes beyond the budget, trials of other methods)."""
    path, want = out / RECIPE_FILE, output_identity(recipe, rounds)
    if not path.is_file():
        atomic.write_json(path, {"schema_version": SCHEMA_VERSION, "recipe": want})
        return
    fix = f"delete {path} if the output should take the new settings"
    have = read_json_file(path, UserError, fix)
    validate(RecipeRecord, have, path, fix)
    old, new = flat(have["recipe"]), flat(want)
    if (key := first_difference(old, new)) is not None:
        made = f"{key} = {old[key]!r}" if key in old else f"no {key}"
        now = repr(new[key]) if key in new else "none"
        raise UserError(f"{out} was made with {made}, not {now}; rerun with the same recipe and options to "
                        f"resume, or choose another --out")


def reproduce(recipe: Recipe, out: Path, *, workers: int = 1, progress: Reporter = SILENT,
              say=lambda msg: None) -> ReproduceResult:
    with sole_writer(Path(out)):  # one reproduction per output directory; each stage holds its own too
        claim_output(Path(out), recipe)
        return _reproduce(recipe, Path(out), workers, progress, say)


def _reproduce(recipe: Recipe, out: Path, workers: int, progress: Reporter, say) -> ReproduceResult:
    lay = ReproduceLayout(out)
    res = ReproduceResult(lay)

    t0 = time.perf_counter()
    res.collected = collect_stage(recipe, lay, workers=workers, progress=progress, say=say)
    res.stage_seconds["collect"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("augment")
    res.dataset = augment_stage(recipe, [lay.run(t) for t in recipe_tasks(recipe)], lay.data)
    res.stage_seconds["augment"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("train")
    res.metrics = train_stage(recipe, lay.data, lay.mdes)
    res.stage_seconds["train"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    res.results = eval_stage(recipe, lay.mdes, lay.eval, workers=workers, progress=progress, say=say)
    res.stage_seconds["eval"] = time.perf_counter() - t0
    return res
