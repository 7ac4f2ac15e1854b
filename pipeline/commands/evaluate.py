"""`pipe eval`: the planner with learned MDEs against the baselines."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars
from planner.constants import METHODS, TASKS
from planner.methods import needing_mdes


@app.command("eval", short_help="Evaluate the planner with MDEs against the baselines.")
def eval_cmd(
    task: str = typer.Option(..., "--task", help=f"Task: {', '.join(TASKS)}."),
    mdes: Optional[Path] = typer.Option(None, "--mdes", help="MDE directory written by `pipe train`: needed by "
                                        f"{' and '.join(needing_mdes(METHODS))}; the baselines alone run without it."),
    trials: Optional[int] = options.count(None, "--trials", help="Held-out start states; every method plans "
                                          "from each. Default: the --recipe's eval.trials."),
    out: Path = options.out_dir(..., help="Evaluation directory: trials.jsonl, results.json, report.md, plots/, "
                                "and eval.json (the MDEs and settings a resumed evaluation must match).",
                                kind="evaluation"),
    methods: Optional[list[str]] = typer.Option(None, "--methods", help=f"Methods to run (repeat the option); "
                                                f"default all: {', '.join(METHODS)}."),
    seed: Optional[int] = options.stage_seed("Base seed of the held-out trial seeds."),
    workers: int = options.count(1, "--workers", help="Trials run at once (local process pool)."),
    executor: str = typer.Option("local", "--executor", help="local or ray."),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="Ray cluster (HOST:PORT, or auto: the cluster this machine belongs to; default: $RAY_ADDRESS; with --executor ray)."),
    recipe: Optional[str] = options.recipe(None, "planner limits, the number of trials and the base seed."),
    timeout: Optional[float] = typer.Option(None, "--timeout", help="Planning time limit per trial in seconds "
                                            "(overrides the recipe; default 300)."),
    max_expansions: Optional[int] = options.count(None, "--max-expansions", help="Expansion limit per plan."),
    sim_workers: Optional[int] = options.sim_workers(None, options.MANY_PLANS_SIM_WORKERS),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Plan with every method from the same held-out starts (seeds that collection never uses), execute
    each plan in the world, and record plan found, goal reached (on the true state), planning time, model
    evaluations and expansions. A rerun resumes: finished trials are kept."""
    from pipeline.evaluate.runner import EvalRequest, evaluate
    from pipeline.recipe import load_recipe
    from planner.domain import PlannerSettings

    whole = load_recipe(recipe) if recipe else None
    rec = whole.eval if whole else None
    base = rec.planner if rec else PlannerSettings()
    planner = options.overrides(base, options.TIMEOUT_FLAG, timeout_s=timeout, max_expansions=max_expansions)
    trials = options.recipe_count(trials, whole, "--trials", "eval.trials", lambda r: r.eval.trials)
    req = EvalRequest(task=task, mdes_dir=mdes, trials=trials, out=out,
                      methods=tuple(methods) if methods else METHODS, seed=options.seed_of(seed, whole), workers=workers,
                      executor=executor, ray_address=ray_address, planner=planner,
                      sim_workers=sim_workers or (rec.sim_workers if rec else 1))
    with progress_bars(quiet) as progress:
        results = evaluate(req, progress=progress)
    print_results(results, out)
    beyond = sorted(m for m, r in results.get(req.task, {}).items() if m not in req.methods or r["trials"] > req.trials)
    if beyond:  # trials an earlier run recorded here: kept, and counted by the tables
        Console().print(f"[yellow]{out} also holds earlier {req.task} trials ({', '.join(beyond)}: other methods or "
                        f"more than --trials {req.trials}); the tables count every trial there[/yellow]")


def print_results(results: dict, out: Path) -> None:
    from pipeline.evaluate.results import time_ratio

    console = Console()
    for task, per in results.items():
        table = Table(title=f"evaluation: {task}")
        for col in ("method", "found", "success", "95% CI", "median plan s", "vs sim-only"):
            table.add_column(col, overflow="fold")
        for method, r in per.items():
            ratio = time_ratio(results, task, method)
            table.add_row(method, f"{r['plan_found']}/{r['trials']}", f"{r['success_rate']:.2f}",
                          f"[{r['success_ci95'][0]:.2f}, {r['success_ci95'][1]:.2f}]",
                          f"{r['planning_time_s']['median']:.3f}", "-" if ratio is None else f"{ratio:.3f}")
        console.print(table)
    console.print(f"report: {out / 'report.md'}")
