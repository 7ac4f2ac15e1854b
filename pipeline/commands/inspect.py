"""`pipe inspect`: episodes, transitions per skill, goal rate and model deviations of a run or file."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands.app import app


@app.command("inspect", short_help="Summarise a run or episode: transitions, goal rate, deviations.")
def inspect_cmd(
    path: Path = typer.Argument(..., help="A run directory (pipe collect --out) or one episode .mcap file.",
                                show_default=False),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
) -> None:
    """Summarise a run or an episode file: episodes, transitions per skill, plan-found and goal-reached
    rates, and per skill and model the mean and max deviation of the model's prediction from the
    observed outcome (the paper's measure and the contact-aware one), how often it put a rod on the
    wrong support, and how often it was wrong (wrong support, or off by the task's tolerance).
    Unreadable files of a run, and a manifest that disagrees with the run's files (a cut line, a file
    it does not list or lists but is missing), are listed and make the exit code 1."""
    from pipeline.inspect import inspect_path

    report = inspect_path(path)
    if as_json:
        print(json.dumps(report.to_dict()))
    else:
        _print(report)
    if report.unreadable or report.manifest_problems:
        raise typer.Exit(1)


def _print(report) -> None:
    console = Console()
    n = report.episodes
    summary = Table(title=f"{report.kind}: {report.path}")
    summary.add_column("")
    summary.add_column("value")
    summary.add_row("episodes", f"{n}" + (f" (+{len(report.unreadable)} unreadable)" if report.unreadable else ""))
    summary.add_row("transitions", str(report.transitions))
    for skill, count in report.transitions_per_skill.items():
        summary.add_row(f"  {skill}", str(count))
    summary.add_row("plan found", f"{report.plan_found}/{n}")
    rate = "-" if report.goal_rate is None else f"{report.goal_rate:.0%}"
    summary.add_row("goal reached", f"{report.goal_reached}/{n} ({rate})")
    console.print(summary)
    for problem in report.manifest_problems:
        Console(stderr=True).print(f"[yellow]{problem}; `pipe doctor {report.path}` says more[/yellow]", soft_wrap=True)
    if report.deviations:
        dev = Table(title="deviation of each model's prediction from the observed next state (m)",
                    caption="paper: the paper's measure (mean, max); contact: + 0.1 m per rod on the wrong support; "
                            "support: predictions with a rod on the wrong support; wrong: wrong support or off by "
                            "the task's tolerance; ms: per prediction")
        for col in ("skill", "model"):
            dev.add_column(col, overflow="fold")
        for col in ("n", "paper", "max", "contact", "support", "wrong", "ms"):
            dev.add_column(col, justify="right", no_wrap=True, min_width=len(col))
        for r in report.deviations:
            dev.add_row(r.skill, r.model, str(r.n), f"{r.mean_deviation:.3f}", f"{r.max_deviation:.3f}",
                        f"{r.mean_contact_deviation:.3f}", f"{r.contact_mismatch_rate:.0%}", f"{r.wrong_rate:.0%}",
                        f"{r.mean_compute_s * 1e3:.1f}")
        console.print(dev)
    if report.unreadable:
        bad = Table(title="unreadable files", title_style="bold red")
        bad.add_column("file", no_wrap=True)
        bad.add_column("error")
        for u in report.unreadable:
            bad.add_row(u.file, u.error)
        console.print(bad)
