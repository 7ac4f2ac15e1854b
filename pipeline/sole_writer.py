"""One writer per output directory.

Every stage resumes from what its directory holds: finished episodes, trials, tables and MDEs are
kept, and only what is missing is made. Two runs writing the same directory at once would each
make what the other is making (an episode file written twice, a trial appended twice, a table or an
MDE replaced under the other's feet). So a stage holds its output directory for the whole time it
writes there, and a second run into it is refused with one line before it touches anything.

The hold is an advisory lock (flock) on the directory itself, so no lock file joins the directory's
contents; the kernel drops it when the process ends, however it ends, so a killed run never leaves a
stale lock behind. Where the platform or the file system has no such locks the stage runs unlocked,
as before.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from planner.errors import UserError

try:
    import fcntl
except ImportError:  # not a POSIX system: no advisory locks
    fcntl = None  # type: ignore[assignment]


class DirectoryInUse(UserError):
    """Another process is writing the directory."""


def _missing_dirs(directory: Path) -> list[Path]:
    """`directory` and those of its parents that do not exist yet, deepest first."""
    missing = []
    for d in (directory, *directory.parents):
        if d.exists():
            break
        missing.append(d)
    return missing


@contextmanager
def sole_writer(directory: Path) -> Iterator[None]:
    """Hold `directory` (made if missing) for this process alone while the block writes into it.

    Refuses with DirectoryInUse when another process holds it. Directories made here that are still
    empty when the block ends are removed again: a run refused before it wrote anything leaves
    nothing behind.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise UserError(f"{directory} is a file, not a directory; choose another --out")
    made = _missing_dirs(directory)
    directory.mkdir(parents=True, exist_ok=True)
    fd = os.open(directory, os.O_RDONLY)
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise DirectoryInUse(f"{directory} is being written by another pipe run; wait for it to finish, "
                                     f"or choose another --out") from None
            except OSError:  # a file system without flock (some network mounts): unlocked, as before
                pass
        try:
            yield
        finally:
            for d in made:
                if d.is_dir() and not any(d.iterdir()):
                    d.rmdir()
    finally:
        os.close(fd)  # releases the lock
