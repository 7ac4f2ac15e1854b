"""`pipe reproduce`: collect, augment, train and eval for both tasks on a recipe, each stage resumable."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.augment.augment import AugmentConfig
from pipeline.augment.runs import load_runs
from pipeline.augment.tables import build_tables
from pipeline.collect.runner import CollectRequest, CollectSummary, collect
from pipeline.evaluate.runner import EvalRequest, evaluate
from pipeline.recipe import Recipe
from pipeline.train.trainer import TrainConfig, train_all
from planner.constants import TASKS


@dataclass
class ReproduceLayout:
    root: Path

    def run(self, task: str) -> Path:
        return self.root / "runs" / task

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


def reproduce(recipe: Recipe, out: Path, *, workers: int = 1, show_progress: bool = True,
              say=lambda msg: None) -> ReproduceResult:
    lay = ReproduceLayout(out)
    res = ReproduceResult(lay)
    tasks = [t for t in TASKS if t in recipe.collect.episodes]

    t0 = time.perf_counter()
    for task in tasks:
        say(f"collect {task}: {recipe.collect.episodes[task]} episodes")
        req = CollectRequest(run_dir=lay.run(task), task=task, episodes=recipe.collect.episodes[task],
                             seed=recipe.seed, workers=workers, config=recipe.collect, recipe_name=recipe.name)
        res.collected[task] = collect(req, show_progress=show_progress)
    res.stage_seconds["collect"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("augment")
    sources = load_runs([lay.run(t) for t in tasks])
    aug = AugmentConfig(seed=recipe.seed, n_noise=recipe.augment.n_noise, deviation=recipe.augment.deviation)
    res.dataset = build_tables(sources, lay.data, seed=recipe.seed, n_noise=recipe.augment.n_noise, config=aug)
    res.stage_seconds["augment"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("train")
    cfg = TrainConfig(max_epochs=recipe.train.max_epochs, patience=recipe.train.patience, seed=recipe.seed,
                      dmax=recipe.train.dmax, dmax_precision=recipe.train.dmax_precision)
    res.metrics = train_all(lay.data, lay.mdes, seed=recipe.seed, config=cfg)
    res.stage_seconds["train"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    for task in tasks:
        say(f"eval {task}: {recipe.eval.trials} trials x {len(recipe.eval.methods)} methods")
        req = EvalRequest(task=task, mdes_dir=lay.mdes, trials=recipe.eval.trials, out=lay.eval,
                          methods=recipe.eval.methods, seed=recipe.seed, workers=workers,
                          planner=recipe.eval.planner)
        res.results = evaluate(req, show_progress=show_progress)
    res.stage_seconds["eval"] = time.perf_counter() - t0
    return res
