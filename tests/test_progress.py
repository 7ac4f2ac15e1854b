"""The commands' progress bars (pipeline.commands.progress): one bar per piece of work, counting the
steps a stage reports, drawn only once the first piece starts, and silent when asked."""

from __future__ import annotations

import io

import pytest
from rich.console import Console
from rich.progress import Progress, TextColumn

from pipeline.commands import progress
from pipeline.commands.progress import _Bars, progress_bars
from pipeline.reporting import SILENT


def bars() -> _Bars:
    console = Console(file=io.StringIO(), force_terminal=False, width=100)
    return _Bars(Progress(TextColumn("{task.description} {task.completed}/{task.total} {task.fields[info]}"),
                          console=console))


def test_each_piece_of_work_gets_a_bar_that_counts_its_steps():
    b = bars()
    b.advance("before any piece")  # nothing to count yet: ignored
    assert not b.started and b.bar.tasks == []
    b.start("episodes", 3)
    b.advance()
    b.advance("goal")
    b.start("trials", 2)
    b.advance("plan found")
    first, second = b.bar.tasks
    assert (first.description, first.total, first.completed, first.fields["info"]) == ("episodes", 3, 2, "goal")
    assert (second.description, second.total, second.completed, second.fields["info"]) == ("trials", 2, 1,
                                                                                           "plan found")
    assert b.started and b.bar.live.is_started
    b.bar.stop()


def test_the_display_starts_with_the_first_bar_and_stops_at_the_end(monkeypatch):
    made: list[_Bars] = []

    class Recorded(_Bars):
        def __init__(self, bar) -> None:
            super().__init__(bar)
            made.append(self)

    monkeypatch.setattr(progress, "_Bars", Recorded)
    with progress_bars() as reporter:  # a command stopped at its door: no bar was ever drawn
        pass
    assert not made[0].started and not made[0].bar.live.is_started
    with progress_bars() as reporter:
        reporter.start("tables", 4)
        assert made[1].bar.live.is_started
    assert not made[1].bar.live.is_started  # stopped when the block ends
    with pytest.raises(KeyboardInterrupt), progress_bars() as reporter:
        reporter.start("trials", 2)
        raise KeyboardInterrupt
    assert not made[2].bar.live.is_started  # and when it stops part-way: the terminal is left clean


def test_a_quiet_command_reports_to_nobody():
    with progress_bars(quiet=True) as reporter:
        assert reporter is SILENT
        reporter.start("episodes", 3)
        reporter.advance("goal")
