"""The one progress bar of the commands: stages report progress through callbacks, commands draw it."""

from __future__ import annotations

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


def progress_bar(label: str, quiet: bool = False) -> Progress:
    """A bar `label [====] n/N info elapsed`; add tasks with `info=""` and update `info` as work ends."""
    return Progress(TextColumn(f"[bold]{label}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[info]}"), TimeElapsedColumn(), disable=quiet)
