"""`pipe collect`: planner-driven trajectory collection into ROS 2 MCAP episode files."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars
from planner.constants import TASKS


@app.command("collect", short_help="Collect planner-driven episodes into ROS 2 MCAP files.")
def collect_cmd(
    task: str = typer.Option(..., "--task", help=f"Task: {', '.join(TASKS)}."),
    episodes: Optional[int] = options.count(None, "--episodes", help="Number of episodes the run should hold; "
                                           "a rerun collects only the missing or broken ones. Default: the "
                                           "--recipe's collect.episodes for the task."),
    out: Path = options.out_dir(..., help="Run directory (created): episodes/*.mcap, manifest.jsonl, run.json.", kind="run"),
    seed: Optional[int] = options.stage_seed("Base seed; episode seeds come from (seed, task, index)."),
    workers: int = options.count(1, "--workers", help="Episodes run at once (local process pool)."),
    executor: str = typer.Option("local", "--executor", help="local (serial or process pool) or ray."),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="Ray cluster with --executor ray: "
                                              "HOST:PORT, or auto (the cluster this machine belongs to); "
                                              "default $RAY_ADDRESS, else a local Ray starts."),
    recipe: Optional[str] = options.recipe(None, "planning modes, planner limits, the episode budget and the base seed."),
    mdes: Optional[Path] = typer.Option(None, "--mdes", help="MDEs from `pipe train`: the planner with them "
                                        "(method ours) joins the rotation of planning modes."),
    sim_workers: Optional[int] = options.sim_workers(None, options.MANY_PLANS_SIM_WORKERS),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Collect episodes: each plans from a seeded start with a planning mode from a rotation covering
    all models, executes the plan in the world, and records every model's prediction, deviation and
    compute time for every executed transition. Failed plans and missed goals are kept and flagged."""
    from pipeline.collect.runner import CollectRequest, collect
    from pipeline.recipe import CollectConfig, load_recipe

    rec = load_recipe(recipe) if recipe else None
    episodes = options.recipe_count(episodes, rec, "--episodes", f"collect.episodes for {task}",
                                    lambda r: r.collect.episodes.get(task))
    req = CollectRequest(run_dir=out, task=task, episodes=episodes, seed=options.seed_of(seed, rec), workers=workers, executor=executor,
                         ray_address=ray_address, config=rec.collect if rec else CollectConfig(),
                         recipe_name=rec.name if rec else "default", mdes_dir=mdes,
                         sim_workers=sim_workers or (rec.collect.sim_workers if rec else 1))
    with progress_bars(quiet) as progress:
        summary = collect(req, progress=progress)
    print_summary(summary)
    if len(summary.entries) > req.episodes:  # a run only grows: its episodes beyond the budget stay
        Console().print(f"[yellow]{out} holds {len(summary.entries)} episodes, more than --episodes {req.episodes}; "
                        "the table counts them all, and so does `pipe augment` of the run[/yellow]")


def print_summary(summary) -> None:
    table = Table(title=f"collected: {summary.run_dir}")
    table.add_column("")
    table.add_column("value")
    for k, v in summary.rows():
        table.add_row(k, v)
    Console().print(table)
    for b in summary.verification.broken:
        Console(stderr=True).print(f"[yellow]re-collected {b}[/yellow]")
