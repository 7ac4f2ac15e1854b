"""The `pipe` Typer app that every command module registers on (`pipeline.cli` runs it)."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="pipe",
    help="Learning model preconditions: collect robot episodes, learn where each dynamics model can be "
    "trusted (MDEs), and plan with the cheapest model that can be trusted.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
world_app = typer.Typer(help="Run the pybullet world (the stand-in for the real robot).", no_args_is_help=True)
app.add_typer(world_app, name="world")


def _print_version(value: bool) -> None:
    if value:
        from pipeline import package_version
        from planner.constants import SCHEMA_VERSION

        typer.echo(f"mde-pipeline {package_version()} (episode schema version {SCHEMA_VERSION})")
        raise typer.Exit()


@app.callback()
def _options(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the installed version and the episode schema version it writes, and exit."),
) -> None:
    pass
