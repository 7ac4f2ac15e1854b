"""Evaluation plots: success rate with 95 % intervals, planning time, and model use per skill."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipeline.atomic import atomic_output
from planner.constants import MODELS, TASK_SKILLS

MODEL_COLOURS = {"simulator": "#4c72b0", "analytical-pick-place": "#dd8452", "analytical-drawer": "#55a868"}


def save_figure(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    with atomic_output(path) as f:
        fig.savefig(f, format="png", dpi=110, bbox_inches="tight")


def plot_success(results: dict, path: Path) -> None:
    tasks = list(results)
    fig = Figure(figsize=(4.5 * len(tasks), 3.6))
    for i, task in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), i + 1)
        methods = list(results[task])
        rates = [results[task][m]["success_rate"] for m in methods]
        lo = [r - results[task][m]["success_ci95"][0] for m, r in zip(methods, rates)]
        hi = [results[task][m]["success_ci95"][1] - r for m, r in zip(methods, rates)]
        ax.bar(range(len(methods)), rates, yerr=[lo, hi], capsize=4, color="#4c72b0")
        ax.set_xticks(range(len(methods)), methods, rotation=30, ha="right")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{task}: success (95 % Wilson)")
        ax.set_ylabel("success rate")
    save_figure(fig, path)


def plot_planning_time(trials: list[dict], results: dict, path: Path) -> None:
    tasks = list(results)
    fig = Figure(figsize=(4.5 * len(tasks), 3.6))
    for i, task in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), i + 1)
        methods = list(results[task])
        data = [[t["planning_time_s"] for t in trials if t["task"] == task and t["method"] == m] for m in methods]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=30, ha="right")
        ax.set_yscale("log")
        ax.set_title(f"{task}: planning time")
        ax.set_ylabel("seconds (log)")
    save_figure(fig, path)


def plot_model_use(results: dict, path: Path) -> None:
    """Stacked bars per method and skill: each model's share of the evaluations, with the mean number
    of evaluations per trial written above the bar (shares keep a 3,000-evaluation failed search and
    a 5-evaluation plan readable on one axis)."""
    tasks = list(results)
    bars = max(sum(len(r["model_evals_per_skill"]) for r in results[t].values()) for t in tasks)
    fig = Figure(figsize=(max(5.5, 0.5 * bars) * len(tasks), 4.2))
    for i, task in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), i + 1)
        labels, totals, stacks = [], [], {m: [] for m in MODELS}
        for method, r in results[task].items():
            for skill in (s for s in TASK_SKILLS.get(task, ()) if s in r["model_evals_per_skill"]):
                per = r["model_evals_per_skill"][skill]
                total = sum(per.values())
                labels.append(f"{method}\n{skill}")
                totals.append(total / r["trials"])
                for m in MODELS:
                    stacks[m].append(per.get(m, 0) / total if total else 0.0)
        x = np.arange(len(labels))
        bottom = np.zeros(len(labels))
        for m in MODELS:
            vals = np.array(stacks[m])
            if vals.any():
                ax.bar(x, vals, bottom=bottom, label=m, color=MODEL_COLOURS[m])
                bottom += vals
        for xi, total in zip(x, totals):
            ax.text(xi, 1.01, f"{total:.0f}", ha="center", va="bottom", fontsize=6)
        ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
        ax.set_ylim(0, 1.12)
        ax.set_ylabel("share of model evaluations")
        ax.set_title(f"{task}: model use per skill (evaluations per trial on top)", fontsize=9)
        if bottom.any():  # no bars when no trial evaluated a model: no legend to draw
            ax.legend(fontsize=7, loc="lower right")
    save_figure(fig, path)
