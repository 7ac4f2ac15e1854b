"""`pipe doctor`: check a run directory (errors vs warnings) and optionally salvage truncated files."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands.app import app


@app.command("doctor", short_help="Check a run's files and manifest; --repair salvages truncated files.")
def doctor_cmd(
    run: Path = typer.Argument(..., help="A run directory written by `pipe collect --out`.", show_default=False),
    repair: bool = typer.Option(False, "--repair", help="Salvage the readable prefix of each truncated episode "
                                "file into a new valid file (the original goes to broken/<name>.mcap.orig) "
                                "and update its manifest line; then check again."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
) -> None:
    """Check a run: run.json and schema version, manifest lines, each listed file's presence, sha256,
    summary, CRCs, schema version, NaNs and agreement with the manifest, and files the manifest does
    not list. Exit code 1 when errors remain, 0 otherwise (warnings alone are fine)."""
    from pipeline import doctor

    report = doctor.repair(run) if repair else doctor.diagnose(run)
    if as_json:
        print(json.dumps(report.to_dict()))
    else:
        _print(report, repair)
    if not report.ok:
        raise typer.Exit(1)


def _print(report, repaired: bool) -> None:
    console = Console()
    if repaired:
        rep = Table(title="repair")
        rep.add_column("file", no_wrap=True)
        rep.add_column("result")
        for r in report.repairs:
            rep.add_row(r.file, f"[green]salvaged[/green] {r.messages} messages, {r.n_transitions} transitions; "
                        f"the original is now {r.moved_to}")
        for f in report.repair_failures:
            rep.add_row(f.file, f"[red]not repaired[/red]: {f.message}")
        if report.repairs or report.repair_failures:
            console.print(rep)
        else:
            console.print("nothing to repair (no truncated episode files)")
    if report.findings:
        table = Table(title=f"doctor: {report.run_dir}")
        for col in ("severity", "code", "file"):
            table.add_column(col, no_wrap=True)
        table.add_column("message")
        for f in sorted(report.findings, key=lambda f: (f.severity != "error", f.file, f.code)):
            style = "bold red" if f.severity == "error" else "yellow"
            table.add_row(f"[{style}]{f.severity}[/{style}]", f.code, f.file or "-", f.message)
        console.print(table)
    verdict = "[bold green]ok[/bold green]" if report.ok else "[bold red]errors[/bold red]"
    console.print(f"{verdict}: {report.files_checked} episode files checked, {len(report.errors)} errors, "
                  f"{len(report.warnings)} warnings")
