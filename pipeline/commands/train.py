"""`pipe train`: MDEs from the tables `pipe augment` wrote."""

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


@app.command("train", short_help="Train the MDEs from the tables.")
def train_cmd(
    data: Path = typer.Argument(..., help="Dataset directory written by `pipe augment`."),
    out: Path = options.out_dir(..., help="MDE directory: <skill>__<model>/ (weights, meta.json), metrics.json, "
                                "plots/ (with --per-task, the same under <task>/).", kind="MDE"),
    pairs: Optional[list[str]] = typer.Option(None, "--pairs", help="Only these pairs, e.g. pick__simulator "
                                              "(repeat the option); default all."),
    seed: Optional[int] = options.stage_seed("Training seed (weights are identical for a seed)."),
    recipe: Optional[str] = options.recipe(None, "epochs, patience, dmax rule and the seed."),
    max_epochs: Optional[int] = options.count(None, "--max-epochs", help="Epoch limit (overrides the recipe)."),
    patience: Optional[int] = options.count(None, "--patience", minimum=0, help="Epochs without validation "
                                            "improvement before stopping; 0 stops at the first (overrides the "
                                            "recipe; default 20)."),
    dmax: Optional[str] = typer.Option(None, "--dmax", help="'data': each precondition's threshold chosen on the "
                                       "validation split to reach --dmax-precision; 'capped': the same, but above "
                                       "the task's tolerance only when 1 / (1 - precision) validation rows (20 at "
                                       "0.95) support it; 'tested': as capped, and below every validation row "
                                       "(the row rated safest wrong) only when the rows under the tolerance hold "
                                       "more wrong ones than the precision target leaves to chance (binomial test, "
                                       "p < 0.05); 'paper': appendix Table 5 (overrides the recipe; default tested)."),
    dmax_precision: Optional[float] = typer.Option(None, "--dmax-precision", help="Precision target in (0, 1] of "
                                                   "data-chosen dmax: MDE < dmax must mean deviation < the "
                                                   "task's tolerance this often (default 0.95)."),
    early_stopping: Optional[str] = typer.Option(None, "--early-stopping", help="Rows that decide early stopping: "
                                                 "'augmented': 5 % of the augmented train rows (appendix 7.3); "
                                                 "'episodes': the validation episodes (overrides the recipe; "
                                                 "default augmented). dmax is chosen on the validation "
                                                 "episodes either way."),
    per_task: Optional[bool] = typer.Option(None, "--per-task/--pooled", help="--per-task: one MDE per task, "
                                            "skill and model, each trained on its task's rows only, in "
                                            "OUT/<task>/<skill>__<model>/; --pooled: one per skill and model on "
                                            "every task's rows, as the paper (overrides the recipe's "
                                            "train.per_task; default pooled)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Train one MDE per (skill, model), or per task, skill and model with --per-task: an MLP (2 x 64
    ReLU, Adam lr 5e-3, weight decay 5e-3) on the asymmetric loss (3x on underestimates), early stopping
    on 5 % of the augmented train rows; report test metrics and the precision/recall of the precondition
    at the skill's dmax."""
    from pipeline.augment.tables import read_dataset
    from pipeline.recipe import load_recipe
    from pipeline.train.trainer import TrainConfig, resolve_pairs, train_all, training_units

    rec = load_recipe(recipe) if recipe else None
    base = rec.train if rec else TrainConfig()
    config = options.overrides(base, seed=options.seed_of(seed, rec), max_epochs=max_epochs, patience=patience, dmax=dmax,
                               dmax_precision=dmax_precision, early_stopping=early_stopping, per_task=per_task)
    if dmax_precision is not None and config.dmax == "paper":  # it would be ignored: Table 5 has no target
        raise typer.BadParameter("the 'paper' dmax is appendix Table 5's, chosen for no precision target; give "
                                 "--dmax-precision with --dmax data, capped or tested", param_hint="--dmax-precision")
    dataset = read_dataset(data)
    names = resolve_pairs(pairs, dataset, data)
    with progress_bars(quiet) as progress:
        progress.start("train", len(training_units(dataset, names, config.per_task)))

        def done(pair: str, m: dict) -> None:
            progress.advance(progress_text(pair, m))

        metrics = train_all(data, out, pairs=pairs, seed=config.seed, config=config, progress=done)
    print_metrics(metrics, f"MDEs: {out}")


def progress_text(pair: str, metrics: dict) -> str:
    """The progress line of a trained pair; a pair without test rows has no test MAE (None)."""
    return f"{pair}: test MAE {_fmt(metrics.get('test_mae_cm'))} cm"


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
    # one dmax column per task (TASKS' order), so a row is one line at 120 columns
    tasks = [t for t in TASKS if any(t in (r.get("dmax") or {}) for r in rows)]
    table = Table(title=title)
    # a narrow terminal wraps the figures, never a pair's name
    table.add_column("pair", min_width=max(len(r["pair"]) for r in rows))
    for col in ("rows\ntr/val/test", "epochs\n(best)", "MAE\ncm", "under\n>2 cm", "preci-\nsion", "recall",
                *(f"dmax\n{t.split('-')[-1]}" for t in tasks)):
        table.add_column(col, overflow="fold")
    for r in rows:
        dmax = r.get("dmax") or {}
        table.add_row(r["pair"], "/".join(_fmt(r[k]) for k in ("n_train", "n_val", "n_test")),
                      f"{_fmt(r['epochs_run'])} ({_fmt(r['best_epoch'])})",
                      _fmt(r["test_mae_cm"]), _fmt(r["frac_under_2cm"]), _fmt(r["precision"]), _fmt(r["recall"]),
                      *(f"{dmax[t]:.3f}" if t in dmax else "-" for t in tasks))
    Console().print(table)
    Console().print("on the test rows: the MDE's mean absolute error; under >2 cm, the fraction it underestimates "
                    "by more than 2 cm; precision/recall of the precondition MDE < dmax against the true deviation < the "
                    "task's tolerance (Table 5)")
    for name, m in sorted(metrics.get("pairs", {}).items()):
        for warning in m.get("warnings") or []:
            Console().print(f"warning: {name}: {warning}", soft_wrap=True)
