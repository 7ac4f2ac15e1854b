"""The `pipe` command: one sub-command per pipeline stage, plus tools to look at and repair data."""

from __future__ import annotations

import sys

from pipeline.commands.app import app
from planner.errors import UserError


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
