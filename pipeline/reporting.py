"""How a long stage tells its caller how far it is: a `Reporter` it is given. Stages never draw;
the commands hand them a progress bar (pipeline.commands.progress), tests and libraries `SILENT`."""

from __future__ import annotations

from typing import Protocol


class Reporter(Protocol):
    def start(self, label: str, total: int) -> None:
        """A new piece of work of `total` steps begins."""

    def advance(self, info: str = "") -> None:
        """One step of the current piece is done; `info` says what it found."""


class _Silent:
    def start(self, label: str, total: int) -> None:
        pass

    def advance(self, info: str = "") -> None:
        pass


SILENT: Reporter = _Silent()
