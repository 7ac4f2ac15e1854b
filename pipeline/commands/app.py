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
