"""The `pipe` command: one sub-command per pipeline stage, plus tools to look at and repair data."""

from __future__ import annotations

import os
import sys
from concurrent.futures import BrokenExecutor

from pipeline.commands.app import app
from planner.errors import UserError

LOG_COLUMNS = 160  # width of the tables when the output is not a terminal
INTERRUPTED = 130  # the shell's code for a command stopped by SIGINT (128 + 2); typer returns it on Ctrl-C

# What a stage that stopped part-way leaves behind (every file is written under its final name only
# when complete, pipeline/atomic.py), and how to go on.
KEPT = {
    "collect": "every finished episode is kept and listed in the run's manifest.jsonl; rerun the same "
               "`pipe collect` to collect the rest",
    "eval": "every finished trial is kept in trials.jsonl; rerun the same `pipe eval` to run the rest",
    "augment": "no new dataset.json was written (it is written after every table); rerun `pipe augment`",
    "train": "MDEs finished before are kept whole; rerun the same `pipe train`",
    "reproduce": "every finished episode, table, MDE and trial is kept; rerun the same `pipe reproduce` to resume",
}
KEPT_ELSE = "files finished before are kept whole; rerun the same command"


def _register() -> None:
    # Command modules import their heavy dependencies (pybullet, torch) inside the commands,
    # so `pipe --help` stays fast.
    from pipeline import commands  # noqa: F401


def _kept() -> str:
    command = next((a for a in sys.argv[1:] if not a.startswith("-")), "")
    return KEPT.get(command, KEPT_ELSE)


def _stop(line: str, code: int) -> None:
    print(f"error: {line}", file=sys.stderr)
    sys.exit(code)


def main() -> None:
    """Console entry point: user errors become one line on stderr and exit code 2; a failed write
    (a full disk, ...) or a worker process that died, one line and exit 1; Ctrl-C one line and exit
    130. Each says what was kept."""
    if not sys.stdout.isatty():  # a log or a pipe: rich's 80 columns would cut the tables' names
        os.environ.setdefault("COLUMNS", str(LOG_COLUMNS))
    try:
        _register()
        rc = app(standalone_mode=False)
    except UserError as e:
        _stop(str(e), 2)
    except OSError as e:  # not the user's input: the disk or the system
        where = f": {e.filename}" if e.filename else ""
        _stop(f"{e.strerror or e}{where}; nothing half-written is left: {_kept()}", 1)
    except KeyboardInterrupt:
        rc = INTERRUPTED
    except BrokenExecutor:  # a local worker process died: a signal, the out-of-memory killer, a crash
        _stop(f"a worker process ended abruptly (killed, out of memory, or crashed); nothing half-written is left: "
              f"{_kept()}", 1)
    except Exception as e:  # click's usage errors (vendored inside typer) carry format_message/exit_code
        if hasattr(e, "format_message") and hasattr(e, "exit_code"):
            _stop(e.format_message(), 2)
        raise
    if rc == INTERRUPTED:
        _stop(f"interrupted; {_kept()}", INTERRUPTED)
    sys.exit(rc if isinstance(rc, int) else 0)
