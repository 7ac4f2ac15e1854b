"""A learning curve: the planner's success with MDEs trained on more and more episodes.

The recipe's runs are collected once; each point trains MDEs on the first `fraction` of every
task's episodes (episodes are independent, seeded by index, so a prefix is a smaller collection
of the same kind) and evaluates the chosen methods on the recipe's held-out seeds, the same seeds
at every point.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from pipeline import atomic
from pipeline.augment.source import EpisodeTransitions
from pipeline.evaluate.plots import save_figure
from pipeline.recipe import Recipe
from pipeline.reporting import SILENT, Reporter
from pipeline.reproduce import ReproduceLayout, augment_stage, collect_stage, eval_stage, recipe_tasks, train_stage
from planner.errors import UserError

CURVE_FILE = "curve.json"


def episode_index(ep: EpisodeTransitions) -> int:
    return int(ep.episode.rsplit("_", 1)[1])


@dataclass(frozen=True)
class CurvePoint:
    fraction: float
    episodes: dict[str, int]  # per task

    @property
    def name(self) -> str:
        return "size_" + "_".join(str(n) for n in self.episodes.values())


def curve_points(recipe: Recipe, fractions: list[float]) -> list[CurvePoint]:
    if not fractions or any(not 0 < f <= 1 for f in fractions):
        raise UserError(f"--fractions must be numbers in (0, 1], got {fractions}")
    out = []
    for f in sorted(set(fractions)):
        out.append(CurvePoint(f, {t: max(2, round(f * recipe.collect.episodes[t])) for t in recipe_tasks(recipe)}))
    return out


def learning_curve(recipe: Recipe, out: Path, fractions: list[float], methods: tuple[str, ...], *,
                   workers: int = 1, progress: Reporter = SILENT, say=lambda msg: None) -> dict:
    points = curve_points(recipe, fractions)
    lay = ReproduceLayout(out)
    collect_stage(recipe, lay, workers=workers, progress=progress, say=say)
    runs = [lay.run(t) for t in recipe_tasks(recipe)]
    rows = []
    for pt in points:
        root = out / pt.name
        say(f"{pt.name}: {pt.episodes} episodes")
        augment_stage(recipe, runs, root / "data", keep=lambda e, pt=pt: episode_index(e) < pt.episodes[e.task])
        train_stage(recipe, root / "data", root / "mdes")
        results = eval_stage(recipe, root / "mdes", root / "eval", methods=methods, workers=workers,
                             progress=progress, say=say)
        for task, per in results.items():
            for method, r in per.items():
                j = r.get("judged", {})
                rows.append({"fraction": pt.fraction, "episodes": pt.episodes, "total_episodes": sum(pt.episodes.values()),
                             "task": task, "method": method, "trials": r["trials"], "successes": r["successes"],
                             "success_rate": r["success_rate"], "success_ci95": r["success_ci95"],
                             "trusted_and_wrong_rate": j.get("trusted_and_wrong_rate"),
                             "planning_time_s_median": r["planning_time_s"]["median"]})
    curve = {"recipe": recipe.name, "seed": recipe.seed, "points": rows}
    atomic.write_json(out / CURVE_FILE, curve)
    plot_curve(rows, out / "curve.png")
    return curve


def plot_curve(rows: list[dict], path: Path) -> None:
    tasks = sorted({r["task"] for r in rows})
    fig = Figure(figsize=(4.8 * max(1, len(tasks)), 3.6))
    for i, task in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), i + 1)
        for method in sorted({r["method"] for r in rows if r["task"] == task}):
            pts = sorted((r for r in rows if r["task"] == task and r["method"] == method),
                         key=lambda r: r["total_episodes"])
            x = [sum(r["episodes"].values()) for r in pts]
            y = [r["success_rate"] for r in pts]
            lo = [r["success_rate"] - r["success_ci95"][0] for r in pts]
            hi = [r["success_ci95"][1] - r["success_rate"] for r in pts]
            ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, label=method)
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("training episodes (both tasks)")
        ax.set_ylabel("success rate (95 % Wilson)")
        ax.set_title(task)
        ax.legend(loc="lower right")
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)
