"""`pipe reproduce`: the whole loop on a recipe."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars


@app.command("reproduce", short_help="Collect, augment, train and eval on a recipe (the whole loop).")
def reproduce_cmd(
    recipe: str = options.recipe("small", "every stage's settings (small: CI-sized; paper: 26 + 17 "
                                                  "trajectories, 100 trials per method)."),
    out: Optional[Path] = options.out_dir(None, help="Output directory (default: out/<recipe name>, with --seed out/<recipe name>-seed<SEED>): "
                                       "runs/<task>/, data/, mdes/, eval/, and recipe.json (the settings a rerun "
                                       "must match).", kind="reproduction"),
    seed: Optional[int] = options.recipe_seed(),
    trials: Optional[int] = options.recipe_trials(),
    workers: int = options.count(1, "--workers", help="Episodes and trials run at once (local process pool)."),
    rounds: Optional[int] = options.count(None, "--rounds", help="Collect the recipe's episodes in this many "
                                          "rounds, each planned by ours with the MDEs of the round before "
                                          "(every other episode exploring past dmax); each round retrains "
                                          "and evaluates ours; output in OUT/ROUND_k/ (overrides the recipe's "
                                          "rounds.rounds; 1 = one-shot collection)."),
    one_shot: Optional[bool] = typer.Option(None, "--one-shot/--no-one-shot", help="With --rounds: also "
                                            "collect the same budgets in one shot and evaluate them, for the "
                                            "comparison in OUT/report.md (overrides rounds.one_shot)."),
    sim_workers: Optional[int] = options.sim_workers(None, (
        "Local processes, for collection and evaluation: keep --workers x --sim-workers at most the number of "
        "cores (default: the recipe's, else 1).")),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars."),
) -> None:
    """Collect, augment, train and eval for both tasks, then print one summary. Rerunning the same command
    resumes: finished episodes, trials and rounds are kept."""
    from pipeline.commands.evaluate import print_results
    from pipeline.commands.train import print_metrics
    from pipeline.recipe import load_recipe
    from pipeline.reproduce import reproduce

    rec, suffix = options.whole_loop_recipe(load_recipe(recipe), seed, trials)
    if sim_workers:  # the option overrides both stages' recipe keys
        rec = replace(rec, collect=replace(rec.collect, sim_workers=sim_workers),
                      eval=replace(rec.eval, sim_workers=sim_workers))
    out = out or options.check_out_dir(Path("out") / f"{rec.name}{suffix}", "reproduction")
    console = Console()
    plan = options.overrides(rec.rounds, rounds=rounds, one_shot=one_shot)
    if one_shot and plan.rounds == 1:  # nothing to compare one-shot collection with
        raise typer.BadParameter(f"needs rounds to compare with: add --rounds K (K >= 2); the recipe "
                                 f"{rec.name} collects in one round", param_hint="--one-shot")
    if plan.rounds > 1:
        _reproduce_rounds(rec, out, plan.rounds, plan.one_shot, workers, quiet, console)
        return
    with progress_bars(quiet) as progress:
        result = reproduce(rec, out, workers=workers, progress=progress,
                           say=lambda m: console.print(f"[bold cyan]== {m}[/bold cyan]"))
    table = Table(title=f"reproduce {rec.name}: {out}")
    for col in ("stage", "output", "summary", "seconds"):
        table.add_column(col, overflow="fold")
    for task, s in result.collected.items():
        e = s.entries
        table.add_row(f"collect {task}", str(s.run_dir), f"{len(e)} episodes, {sum(x['n_transitions'] for x in e)} "
                      f"transitions, goal {sum(x['goal_reached'] for x in e)}/{len(e)}", "")
    episodes = sum(len(s.entries) for s in result.collected.values())
    table.add_row("collect, all tasks", str(result.layout.runs), f"{episodes} episodes",
                  f"{result.stage_seconds['collect']:.0f}")
    table.add_row("augment", str(result.layout.data), f"{len(result.dataset.get('pairs', {}))} tables",
                  f"{result.stage_seconds['augment']:.0f}")
    table.add_row("train", str(result.layout.mdes), f"{len(result.metrics.get('pairs', {}))} MDEs",
                  f"{result.stage_seconds['train']:.0f}")
    table.add_row("eval", str(result.layout.eval), "report.md, results.json, plots/",
                  f"{result.stage_seconds['eval']:.0f}")
    print_metrics(result.metrics, "MDE test metrics")
    print_results(result.results, result.layout.eval)
    console.print(table)


def _reproduce_rounds(rec, out: Path, rounds: int, one_shot: bool, workers: int, quiet: bool, console: Console) -> None:
    from pipeline.rounds import reproduce_rounds

    with progress_bars(quiet) as progress:
        summary = reproduce_rounds(rec, out, rounds, one_shot=one_shot, workers=workers, progress=progress,
                                   say=lambda m: console.print(f"[bold cyan]== {m}[/bold cyan]"))
    table = Table(title=f"reproduce {rec.name} in {rounds} rounds: {out}")
    for col in ("collection", "round", "episodes", "task", "success", "trusted and wrong"):
        table.add_column(col, overflow="fold")
    for r in sorted(summary["points"], key=lambda r: (r["task"], r["collection"], r["total_episodes"])):
        tw = "-" if r["trusted_and_wrong_rate"] is None else f"{r['trusted_and_wrong_rate']:.3f}"
        table.add_row(r["collection"], str(r.get("round", "-")), str(r["total_episodes"]), r["task"],
                      f"{r['successes']}/{r['trials']}", tw)
    console.print(table)
    console.print(f"report: {out / 'report.md'}, plot: {out / 'rounds.png'}")
