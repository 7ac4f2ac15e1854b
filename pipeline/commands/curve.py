"""`pipe learning-curve`: success of planning with MDEs against the number of training episodes."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars


@app.command("learning-curve", short_help="Success against the number of training episodes.")
def learning_curve_cmd(
    recipe: str = options.recipe("large", "its collection is the largest point (large: three "
                                                  "times the paper's episodes)."),
    out: Optional[Path] = options.out_dir(None, help="Output directory (default: out/curve-<recipe>, with --seed out/curve-<recipe>-seed<SEED>): "
                                       "runs/, size_*/ (data, mdes, eval), curve.json, curve.png, and recipe.json (the "
                                       "settings a rerun must match).", kind="reproduction"),
    fractions: str = typer.Option("0.167,0.333,0.667,1", "--fractions", help="Comma-separated shares (each in (0, 1]) of the "
                                  "recipe's episodes per task, one point each (the first episodes of each run)."),
    methods: str = typer.Option("ours", "--methods", help="Comma-separated planning methods to evaluate at "
                                "every point."),
    seed: Optional[int] = options.recipe_seed(),
    trials: Optional[int] = options.recipe_trials(),
    workers: int = options.count(1, "--workers", help="Episodes and trials run at once (local process pool)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars."),
) -> None:
    """Collect the recipe's runs once, then for each fraction train MDEs on the first episodes of every
    run and evaluate the methods on the recipe's held-out seeds (the same at every point); writes
    curve.json and curve.png, which hold every point made in OUT so far (a rerun with other fractions
    adds its points). Rerunning resumes."""
    from pipeline.curve import CurveRequest, learning_curve
    from pipeline.recipe import load_recipe

    rec, suffix = options.whole_loop_recipe(load_recipe(recipe), seed, trials)
    out = out or options.check_out_dir(Path("out") / f"curve-{rec.name}{suffix}", "reproduction")
    req = CurveRequest(rec, out, fractions, methods, workers)
    console = Console()
    with progress_bars(quiet) as progress:
        curve = learning_curve(req, progress=progress, say=lambda m: console.print(f"[bold cyan]== {m}[/bold cyan]"))
    table = Table(title=f"learning curve {rec.name}: {out}")
    for col in ("episodes", "task", "method", "success", "95 % CI", "trusted and wrong", "median plan s"):
        table.add_column(col, overflow="fold")
    for r in curve["points"]:
        tw = r["trusted_and_wrong_rate"]
        table.add_row("+".join(str(n) for n in r["episodes"].values()), r["task"], r["method"],
                      f"{r['successes']}/{r['trials']}", f"[{r['success_ci95'][0]:.2f}, {r['success_ci95'][1]:.2f}]",
                      "-" if tw is None else f"{tw:.3f}", f"{r['planning_time_s_median']:.3f}")
    console.print(table)
    console.print(f"plot: {out / 'curve.png'}")
