"""`pipe augment` and `pipe train`: leak-free, augmented tables from runs, then MDEs from the tables."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from pipeline.cli import app
from pipeline.commands import options


def _bar(label: str, quiet: bool) -> Progress:
    return Progress(TextColumn(f"[bold]{label}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[info]}"), TimeElapsedColumn(), disable=quiet)


@app.command("augment", short_help="Build leak-free augmented tables from runs.")
def augment_cmd(
    runs: list[Path] = typer.Argument(..., help="Run directories written by `pipe collect` (or `pipe import-bag`)."),
    out: Path = options.out_dir(..., help="Dataset directory: tables/<skill>__<model>.parquet and dataset.json."),
    recipe: Optional[str] = typer.Option(None, "--recipe", help="Recipe name or TOML file: number of noisy copies."),
    n_noise: Optional[int] = options.count(None, "--n-noise", minimum=0, help="Noisy copies of every training row "
                                          "(overrides the recipe; default 20)."),
    seed: int = options.seed(0, help="Seed of the episode split and of the noise."),
    deviation: Optional[str] = typer.Option(None, "--deviation", help="Deviation measure of the labels: "
                                            "'contact' (paper + a penalty per rod on the wrong support) or "
                                            "'paper' (overrides the recipe; default contact)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Build one table per (skill, model): features, deviation label, split by episode (15 % test, then
    15 % of the rest validation, both before augmentation), and the training split augmented by rod swap
    and Gaussian noise (1 cm on state, 3 cm on parameter positions)."""
    from pipeline.augment.runs import count_episodes, load_runs
    from pipeline.augment.tables import build_tables
    from pipeline.recipe import load_recipe

    from pipeline.augment.augment import AugmentConfig

    rec = load_recipe(recipe).augment if recipe else None
    noise = n_noise if n_noise is not None else (rec.n_noise if rec else 20)
    config = AugmentConfig(seed=seed, n_noise=noise,
                           deviation=deviation if deviation is not None else (rec.deviation if rec else "contact"))
    with _bar("read runs", quiet) as bar:
        t = bar.add_task("read", total=count_episodes(runs), info="")
        sources = load_runs(runs, on_episode=lambda: bar.update(t, advance=1))
    dataset = build_tables(sources, out, seed=seed, n_noise=noise, config=config)
    table = Table(title=f"dataset: {out} (deviation: {config.deviation})")
    for col in ("pair", "train", "val", "test", "episodes train/val/test"):
        table.add_column(col)
    for name, info in sorted(dataset["pairs"].items()):
        rows = info.get("rows", {})
        eps = info.get("episodes", {})
        table.add_row(name, str(rows.get("train", 0)), str(rows.get("val", 0)), str(rows.get("test", 0)),
                      "/".join(str(eps.get(s, 0)) for s in ("train", "val", "test")))
    Console().print(table)


@app.command("train", short_help="Train the MDEs from the tables.")
def train_cmd(
    data: Path = typer.Argument(..., help="Dataset directory written by `pipe augment`."),
    out: Path = options.out_dir(..., help="MDE directory: <skill>__<model>/ (weights, meta.json), metrics.json, plots/."),
    pairs: Optional[list[str]] = typer.Option(None, "--pairs", help="Only these pairs, e.g. pick__simulator "
                                              "(repeat the option); default all."),
    seed: int = options.seed(0, help="Training seed (weights are identical for a seed)."),
    recipe: Optional[str] = typer.Option(None, "--recipe", help="Recipe name or TOML file: epochs and patience."),
    max_epochs: Optional[int] = options.count(None, "--max-epochs", help="Epoch limit (overrides the recipe)."),
    patience: Optional[int] = options.count(None, "--patience", help="Epochs without validation improvement "
                                           "before stopping, >= 1 (overrides the recipe)."),
    dmax: Optional[str] = typer.Option(None, "--dmax", help="'data': each precondition's threshold chosen on the "
                                       "validation split to reach --dmax-precision; 'paper': appendix Table 5 "
                                       "(overrides the recipe; default data)."),
    dmax_precision: Optional[float] = typer.Option(None, "--dmax-precision", help="Precision target in (0, 1] of "
                                                   "data-chosen dmax: MDE < dmax must mean deviation < the "
                                                   "task's tolerance this often (default 0.95)."),
    early_stopping: Optional[str] = typer.Option(None, "--early-stopping", help="Rows that decide early stopping: "
                                                 "'augmented': 5 %% of the augmented train rows (appendix 7.3); "
                                                 "'episodes': the validation episodes (overrides the recipe; "
                                                 "default augmented). dmax is chosen on the validation "
                                                 "episodes either way."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Train one MDE per (skill, model): an MLP (2 x 64 ReLU, Adam lr 5e-3, weight decay 5e-3) on the
    asymmetric loss (3x on underestimates), early stopping on 5 % of the augmented train rows; report test metrics and
    the precision/recall of the precondition at the skill's dmax."""
    from pipeline.augment.tables import read_dataset
    from pipeline.recipe import TrainRecipe, load_recipe
    from pipeline.train.trainer import TrainConfig, train_all

    rec = load_recipe(recipe).train if recipe else TrainRecipe()
    config = TrainConfig(max_epochs=max_epochs if max_epochs is not None else rec.max_epochs,
                         patience=patience if patience is not None else rec.patience, seed=seed,
                         dmax=dmax if dmax is not None else rec.dmax,
                         dmax_precision=dmax_precision if dmax_precision is not None else rec.dmax_precision,
                         early_stopping=early_stopping if early_stopping is not None else rec.early_stopping)
    n_pairs = len(pairs) if pairs else len(read_dataset(data)["pairs"])
    with _bar("train", quiet) as bar:
        t = bar.add_task("train", total=n_pairs, info="")

        def done(pair: str, m: dict) -> None:
            bar.update(t, advance=1, info=f"{pair}: test MAE {m.get('test_mae_cm', float('nan')):.2f} cm")

        metrics = train_all(data, out, pairs=pairs, seed=seed, config=config, progress=done)
    print_metrics(metrics, f"MDEs: {out}")


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def print_metrics(metrics: dict, title: str) -> None:
    from pipeline.train.trainer import summary_rows

    rows = summary_rows(metrics)
    if not rows:
        return
    table = Table(title=title)
    for col in ("pair", "rows tr/val/test", "epochs (best)", "test MAE cm", "under >2cm", "precision", "recall", "dmax"):
        table.add_column(col)
    for r in rows:
        dmax = ", ".join(f"{t.split('-')[-1]} {v:.3f}" for t, v in (r.get("dmax") or {}).items())
        table.add_row(r["pair"], f"{r['n_train']}/{r['n_val']}/{r['n_test']}", f"{r['epochs_run']} ({r['best_epoch']})",
                      _fmt(r["test_mae_cm"]), _fmt(r["frac_under_2cm"]), _fmt(r["precision"]), _fmt(r["recall"]), dmax)
    Console().print(table)
    Console().print("precision/recall: of the precondition MDE < dmax against the true deviation < the task's "
                    "tolerance (Table 5), on test")
