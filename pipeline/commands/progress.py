"""The one progress bar of the commands: stages report through a `Reporter`, this draws it."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from pipeline.reporting import SILENT, Reporter


class _Bars:
    """One bar per piece of work, `label [====] n/N info elapsed`. The display starts with the first
    bar, so a command that stops at its door (a bad path, a bad recipe) prints its error alone."""

    def __init__(self, bar: Progress) -> None:
        self.bar = bar
        self.task: TaskID | None = None
        self.started = False

    def start(self, label: str, total: int) -> None:
        if not self.started:
            self.bar.start()
            self.started = True
        self.task = self.bar.add_task(label, total=total, info="")

    def advance(self, info: str = "") -> None:
        if self.task is not None:
            self.bar.update(self.task, advance=1, info=info)


@contextmanager
def progress_bars(quiet: bool = False) -> Iterator[Reporter]:
    """A Reporter that draws rich progress bars while the block runs; with `quiet`, one that is silent."""
    if quiet:
        yield SILENT
        return
    bars = _Bars(Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                          TextColumn("{task.fields[info]}"), TimeElapsedColumn()))
    try:
        yield bars
    finally:
        if bars.started:
            bars.bar.stop()
