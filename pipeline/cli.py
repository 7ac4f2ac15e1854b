"""The `pipe` command: one sub-command per pipeline stage, plus tools to look at and repair data."""

from __future__ import annotations

import sys

import typer

from planner.errors import UserError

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


def _register() -> None:
    # Command modules import their heavy dependencies (pybullet, torch) inside the commands,
    # so `pipe --help` stays fast.
    from pipeline import commands  # noqa: F401


def main() -> None:
    """Console entry point: user errors become one line on stderr and exit code 2."""
    _register()
    try:
        rc = app(standalone_mode=False)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except Exception as e:  # click's usage errors (vendored inside typer) carry format_message/exit_code
        if hasattr(e, "format_message") and hasattr(e, "exit_code"):
            print(f"error: {e.format_message()}", file=sys.stderr)
            sys.exit(2)
        raise
    sys.exit(rc if isinstance(rc, int) else 0)
