"""`pipe augment`: leak-free, augmented tables from runs."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars


@app.command("augment", short_help="Build leak-free augmented tables from runs.")
def augment_cmd(
    runs: list[Path] = typer.Argument(..., help="Run directories written by `pipe collect` (or `pipe import-bag`)."),
    out: Path = options.out_dir(..., help="Dataset directory: tables/<skill>__<model>.parquet and dataset.json.",
                                kind="dataset"),
    recipe: Optional[str] = options.recipe(None, "the number of noisy copies, the deviation and the seed."),
    n_noise: Optional[int] = options.count(None, "--n-noise", minimum=0, help="Noisy copies of every training row "
                                          "(overrides the recipe; default 20)."),
    seed: Optional[int] = options.stage_seed("Seed of the episode split and of the noise."),
    deviation: Optional[str] = typer.Option(None, "--deviation", help="Deviation measure of the labels: "
                                            "'contact' (paper + a penalty per rod on the wrong support) or "
                                            "'paper' (overrides the recipe; default contact)."),
    exclude: Optional[list[str]] = typer.Option(None, "--exclude", metavar="EPISODE", help="Leave this episode "
                                                "out of the tables, by its id in dataset.json's splits (<run "
                                                "directory name>/episode_NNNNNN); repeat for more. To measure what "
                                                "one episode taught the MDEs: train and evaluate with and without it."),
    splits_from: Optional[Path] = typer.Option(None, "--splits-from", metavar="DATA", help="Keep each episode in "
                                               "the split another dataset (its dataset.json) gave it, so that tables "
                                               "with and without an episode differ by that episode alone; episodes "
                                               "it lacks are split among themselves, as collection rounds do."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Build one table per (skill, model): features, deviation label, split by episode (15 % test, then
    15 % of the rest validation, both before augmentation), and the training split augmented by rod swap
    and Gaussian noise (1 cm on state, 3 cm on parameter positions)."""
    from pipeline.augment.config import AugmentConfig
    from pipeline.augment.runs import load_runs
    from pipeline.augment.splits import episode_splits
    from pipeline.augment.tables import build_tables, read_dataset
    from pipeline.recipe import load_recipe
    from pipeline.runs.kinds import require_run_dir

    rec = load_recipe(recipe) if recipe else None
    base = rec.augment if rec else AugmentConfig()
    config = options.overrides(base, seed=options.seed_of(seed, rec), n_noise=n_noise, deviation=deviation)
    for run in runs:
        require_run_dir(run)
    splits = read_dataset(splits_from)["splits"] if splits_from else None  # before the runs are read
    with progress_bars(quiet) as progress:
        sources = load_runs(runs, progress)
    excluded = set(exclude or ())
    unknown = sorted(excluded - {s.episode for s in sources})
    if unknown:
        raise typer.BadParameter(f"{unknown[0]} is no episode of the runs given (ids are <run directory "
                                 f"name>/episode_NNNNNN, e.g. {sources[0].episode})", param_hint="--exclude")
    sources = [s for s in sources if s.episode not in excluded]
    pinned = None if splits is None else episode_splits(splits)
    dataset = build_tables(sources, out, config, pinned=pinned)
    table = Table(title=f"dataset: {out} (deviation: {config.deviation})")
    for col in ("pair", "train", "val", "test", "episodes train/val/test"):
        table.add_column(col, overflow="fold")
    for name, info in sorted(dataset["pairs"].items()):
        rows = info.get("rows", {})
        eps = info.get("episodes", {})
        table.add_row(name, str(rows.get("train", 0)), str(rows.get("val", 0)), str(rows.get("test", 0)),
                      "/".join(str(eps.get(s, 0)) for s in ("train", "val", "test")))
    Console().print(table)
    if excluded:
        Console().print(f"left out: {', '.join(sorted(excluded))}"
                        + (f"; the others in their splits of {splits_from}" if splits_from else ""))
    untrainable = sorted(name for name, info in dataset["pairs"].items() if not info.get("rows", {}).get("train"))
    if untrainable:  # pipe train refuses such a pair; say so while the cause (too few episodes) is in view
        Console().print(f"[yellow]no train rows for {', '.join(untrainable)}: `pipe train` cannot fit them; collect "
                        f"more episodes with those skills[/yellow]")
