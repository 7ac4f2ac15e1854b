"""A learning curve: the planner's success with MDEs trained on more and more episodes.

The recipe's runs are collected once; each point trains MDEs on the first `fraction` of every
task's episodes (episodes are independent, seeded by index, so a prefix is a smaller collection
of the same kind) and evaluates the chosen methods on the recipe's held-out seeds, the same seeds
at every point. curve.json and curve.png hold every point made in the output directory so far: a
rerun with other fractions adds its points to the earlier ones (and makes again those it repeats).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from matplotlib.figure import Figure
from pydantic import BeforeValidator, Field

from pipeline import atomic
from pipeline.augment.source import EpisodeTransitions
from pipeline.evaluate.plots import save_figure
from pipeline.recipe import Recipe
from pipeline.reporting import SILENT, Reporter
from pipeline.reproduce import (
    ReproduceLayout, augment_stage, claim_output, collect_stage, eval_stage, recipe_tasks, train_stage,
)
from pipeline.runs.schemas import CurveRecord, validate
from pipeline.sole_writer import sole_writer
from planner.errors import UserError
from planner.methods import UniqueMethods
from planner.schema import AtLeastOne, NumberText, comma_separated, read_json_file, request

CURVE_FILE = "curve.json"
SERIES_MARKERS = ("o", "s", "^", "D", "v")
SERIES_LINES = ("-", "--", ":", "-.")


def episode_number(episode_id: str) -> int:
    """The number of an episode id `<run>/episode_000012` (pipeline.augment.runs)."""
    return int(episode_id.rsplit("_", 1)[1])


def episode_index(ep: EpisodeTransitions) -> int:
    return episode_number(ep.episode)


@dataclass(frozen=True)
class CurvePoint:
    fraction: float
    episodes: dict[str, int]  # per task

    @property
    def name(self) -> str:
        return "size_" + "_".join(str(n) for n in self.episodes.values())


Share = Annotated[NumberText, Field(gt=0, le=1)]  # of a recipe's episodes per task


def _some_shares(value):
    shares = comma_separated(value)
    if not shares:
        raise ValueError("no shares given, e.g. 0.5,1")
    return shares


@request
class CurveRequest:
    """What `pipe learning-curve` is asked for, declared: a refusal is one line naming the option."""

    recipe: Recipe
    out: Path
    fractions: Annotated[tuple[Share, ...], BeforeValidator(_some_shares)] = (1.0,)
    methods: Annotated[UniqueMethods, BeforeValidator(comma_separated)] = ("ours",)
    workers: AtLeastOne = 1

    def __post_init__(self) -> None:
        given: dict[tuple[int, ...], float] = {}  # episodes per task -> the share that gives them
        for pt in curve_points(self.recipe, self.fractions):
            key, f = tuple(pt.episodes.values()), pt.fraction
            if key in given:
                same = "is given twice" if given[key] == f else f"and {given[key]:g} both give {pt.name}"
                raise UserError(f"--fractions: {f:g} {same} (episodes per task, at least 2): the same point would "
                                f"be trained and evaluated twice; give shares further apart")
            given[key] = f


def curve_point(recipe: Recipe, fraction: float) -> CurvePoint:
    """The first episodes of each run that `fraction` of the recipe's takes: at least 2 per task."""
    return CurvePoint(fraction, {t: max(2, round(fraction * recipe.collect.episodes[t])) for t in recipe_tasks(recipe)})


def curve_points(recipe: Recipe, fractions: tuple[float, ...]) -> list[CurvePoint]:
    """The points of `fractions` from the smallest up; CurveRequest has refused shares that give the same point."""
    return [curve_point(recipe, f) for f in sorted(fractions)]


def learning_curve(req: CurveRequest, *, progress: Reporter = SILENT, say=lambda msg: None) -> dict:
    with sole_writer(req.out):  # one learning curve per output directory; each stage holds its own too
        claim_output(req.out, req.recipe)
        return _learning_curve(req.recipe, req.out, curve_points(req.recipe, req.fractions), req.methods,
                               req.workers, progress, say)


def _learning_curve(recipe: Recipe, out: Path, points: list[CurvePoint], methods: tuple[str, ...], workers: int,
                    progress: Reporter, say) -> dict:
    earlier = earlier_points(out / CURVE_FILE)  # read first: a damaged file stops the call before any stage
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
        rows += point_rows(results, pt.episodes, fraction=pt.fraction)
    made = {tuple(pt.episodes.values()) for pt in points}
    rows = sorted([r for r in earlier if tuple(r["episodes"].values()) not in made] + rows,
                  key=lambda r: r["total_episodes"])  # stable: each point's rows keep their order
    curve = {"recipe": recipe.name, "seed": recipe.seed, "points": rows}
    atomic.write_json(out / CURVE_FILE, curve)
    plot_curve(rows, out / "curve.png")
    return curve


def earlier_points(path: Path) -> list[dict]:
    """The rows of curve.json as an earlier call left it (none before the first), checked against its
    schema: claim_output has made sure that call had this recipe."""
    if not path.is_file():
        return []
    fix = f"delete {path}; a rerun makes it again from this call's points"
    record = read_json_file(path, UserError, fix)
    validate(CurveRecord, record, path, fix)
    return record["points"]


def point_rows(results: dict, episodes: dict[str, int], **extra) -> list[dict]:
    """One row per task and method of an evaluation's results, at a number of training episodes."""
    rows = []
    for task, per in results.items():
        for method, r in per.items():
            j = r.get("judged", {})
            rows.append({**extra, "episodes": episodes, "total_episodes": sum(episodes.values()),
                         "task": task, "method": method, "trials": r["trials"], "successes": r["successes"],
                         "success_rate": r["success_rate"], "success_ci95": r["success_ci95"],
                         "trusted_and_wrong_rate": j.get("trusted_and_wrong_rate"),
                         "trusted_and_wrong_ci95": j.get("trusted_and_wrong_ci95"),
                         "planning_time_s_median": r["planning_time_s"]["median"]})
    return rows


def plot_curve(rows: list[dict], path: Path, series: str = "method", trusted_and_wrong: bool = False) -> None:
    """Success (and, with `trusted_and_wrong`, that rate below it) against training episodes, one
    panel per task and one line per value of `series`."""
    tasks = sorted({r["task"] for r in rows})
    metrics = [("success_rate", "success_ci95", "success rate (95 % Wilson)")]
    if trusted_and_wrong:
        metrics.append(("trusted_and_wrong_rate", "trusted_and_wrong_ci95", "trusted and wrong (95 % Wilson)"))
    fig = Figure(figsize=(4.8 * max(1, len(tasks)), 3.6 * len(metrics)), layout="constrained")  # no overlaps
    for m, (key, ci, label) in enumerate(metrics):
        for i, task in enumerate(tasks):
            ax = fig.add_subplot(len(metrics), len(tasks), m * len(tasks) + i + 1)
            here = [r for r in rows if r["task"] == task and r[key] is not None]
            names = sorted({r[series] for r in here})
            xs = [r["total_episodes"] for r in here] or [0]
            # series side by side, so that equal points (common at a tie) do not hide each other
            step = 0.015 * max(1, max(xs) - min(xs))
            for j, name in enumerate(names):
                pts = sorted((r for r in here if r[series] == name), key=lambda r: r["total_episodes"])
                x = [r["total_episodes"] + (j - (len(names) - 1) / 2) * step for r in pts]
                y = [r[key] for r in pts]
                style = {"marker": SERIES_MARKERS[j % len(SERIES_MARKERS)], "capsize": 3, "label": name,
                         "linestyle": SERIES_LINES[j % len(SERIES_LINES)]}
                if all(r.get(ci) for r in pts):
                    yerr = [[r[key] - r[ci][0] for r in pts], [r[ci][1] - r[key] for r in pts]]
                    ax.errorbar(x, y, yerr=yerr, **style)
                else:  # rows written before the interval was recorded
                    ax.errorbar(x, y, **style)
            ax.set_ylim(0, 1.05 if key == "success_rate" else None)
            ax.set_xlabel("training episodes (both tasks)")
            ax.set_ylabel(label)
            ax.set_title(task)
            ax.legend(loc="best")
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)
