"""`pipe reproduce`: the whole loop on a recipe."""

from __future__ import annotations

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
    recipe: str = typer.Option("small", "--recipe", help="small (CI-sized), paper (26 + 17 trajectories, 100 "
                               "trials per method), or a TOML file."),
    out: Optional[Path] = options.out_dir(None, help="Output directory (default: out/<recipe name>): "
                                       "runs/<task>/, data/, mdes/, eval/."),
    workers: int = options.count(1, "--workers", help="Episodes and trials run at once (local process pool)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars."),
) -> None:
    """Collect, augment, train and eval for both tasks, then print one summary. Rerunning the same command
    resumes: finished episodes and trials are kept."""
    from pipeline.commands.evaluate import print_results
    from pipeline.commands.train import print_metrics
    from pipeline.recipe import load_recipe
    from pipeline.reproduce import reproduce

    rec = load_recipe(recipe)
    out = out or Path("out") / rec.name
    console = Console()
    with progress_bars(quiet) as progress:
        result = reproduce(rec, out, workers=workers, progress=progress,
                           say=lambda m: console.print(f"[bold cyan]== {m}[/bold cyan]"))
    table = Table(title=f"reproduce {rec.name}: {out}")
    for col in ("stage", "output", "summary", "seconds"):
        table.add_column(col)
    for task, s in result.collected.items():
        e = s.entries
        table.add_row(f"collect {task}", str(s.run_dir), f"{len(e)} episodes, {sum(x['n_transitions'] for x in e)} "
                      f"transitions, goal {sum(x['goal_reached'] for x in e)}/{len(e)}", "")
    table.add_row("", "", "", f"{result.stage_seconds['collect']:.0f}")
    table.add_row("augment", str(result.layout.data), f"{len(result.dataset.get('pairs', {}))} tables",
                  f"{result.stage_seconds['augment']:.0f}")
    table.add_row("train", str(result.layout.mdes), f"{len(result.metrics.get('pairs', {}))} MDEs",
                  f"{result.stage_seconds['train']:.0f}")
    table.add_row("eval", str(result.layout.eval), "report.md, results.json, plots/",
                  f"{result.stage_seconds['eval']:.0f}")
    print_metrics(result.metrics, "MDE test metrics")
    print_results(result.results, result.layout.eval)
    console.print(table)
