"""Stages whose implementation has not landed yet say so instead of failing obscurely."""

from __future__ import annotations

import typer

from pipeline.cli import app

_PENDING = {
    "reproduce": "Run collect, augment, train and eval on a recipe.",
}


def _pending(name: str, summary: str) -> None:
    @app.command(name, help=f"{summary} (not yet available)", context_settings={"ignore_unknown_options": True,
                                                                                "allow_extra_args": True})
    def _cmd(ctx: typer.Context) -> None:
        typer.echo(f"error: `pipe {name}` is not yet available in this version", err=True)
        raise typer.Exit(2)


for _name, _summary in _PENDING.items():
    _pending(_name, _summary)
