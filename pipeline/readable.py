"""Paths a stage reads that are neither a file nor a directory: a FIFO, a device or a socket would
block a read or never end it, so each door refuses them before opening anything."""

from __future__ import annotations

import stat
from pathlib import Path

KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
         (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def special_kind(path: Path) -> str | None:
    """What `path` is when it exists and is neither a regular file nor a directory, else None."""
    try:
        mode = Path(path).stat().st_mode
    except OSError:  # missing or unreadable: the reader's own error says so
        return None
    return next((name for test, name in KINDS if test(mode)), None)
