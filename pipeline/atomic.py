"""Crash-safe file writing: a file appears under its final name only when it is complete."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import IO

TMP_SUFFIX = ".tmp"


def nearest_existing(path: Path) -> Path:
    """`path` or its nearest existing parent: where a new file or folder at `path` would be made."""
    existing = Path(path)
    while not existing.exists() and existing.parent != existing:
        existing = existing.parent
    return existing


def writable(folder: Path) -> bool:
    """Whether this process may make files in `folder` (False on a read-only mount, even for root)."""
    return os.access(folder, os.W_OK | os.X_OK)


def fsync_dir(directory: Path) -> None:
    """Make a rename in `directory` durable; not every platform can open a directory."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path: Path) -> None:
    """Make a file written by another library durable before it is renamed into place."""
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def fsync_tree(root: Path) -> None:
    """fsync every file and folder below `root` (a directory built by another library)."""
    for folder, _dirs, files in os.walk(root):
        for name in files:
            fsync_file(Path(folder) / name)
        fsync_dir(Path(folder))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


@contextlib.contextmanager
def staged_dir(out: Path, what: str) -> Iterator[Path]:
    """A hidden folder next to `out` (`.OUT.<what>-PID`) to build a whole directory in before it is
    renamed into place; removed afterwards, whatever happens. Staging folders left by processes that
    no longer run (killed) are removed first."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    prefix = f".{out.name}.{what}-"
    for old in out.parent.glob(prefix + "*"):
        pid = old.name[len(prefix):]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(old, ignore_errors=True)
    staging = out.parent / f"{prefix}{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        with naming(out, instead_of=staging):  # the folder the user asked for, not the hidden one
            yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def naming(path: Path, instead_of: Path | None = None) -> Iterator[None]:
    """A failed write (a full disk, ...) names the file it was writing: an OSError raised by a write
    to an open file carries no file name, and the user's message would name nothing. One naming a
    file under `instead_of` (a private staging folder) names `path` instead."""
    try:
        yield
    except OSError as e:
        if e.filename is None or (instead_of is not None and Path(e.filename).is_relative_to(instead_of)):
            e.filename = str(path)
        raise


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[IO[bytes]]:
    """Write to `<name>.tmp` in the same directory, fsync, rename; on error the temporary goes away."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with naming(path), open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_bytes(path: Path, data: bytes) -> None:
    with atomic_output(path) as f:
        f.write(data)


def write_json(path: Path, obj) -> None:
    write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def append_line(path: Path, line: str) -> None:
    """Append one line and make it durable before returning (manifests are append-only logs).

    A last line cut by a crash (no final newline) is ended first, so the new line stays whole. A write
    that fails (a full disk) or is interrupted takes back what it wrote: the log ends as it was."""
    with naming(path):
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            size = os.fstat(fd).st_size
            cut = size > 0 and os.pread(fd, 1, size - 1) != b"\n"
            data = memoryview(("\n" if cut else "").encode() + line.rstrip("\n").encode("utf-8") + b"\n")
            try:
                while data:  # os.write may write part of it
                    data = data[os.write(fd, data):]
                os.fsync(fd)
            except BaseException:  # a full disk, or a Ctrl-C between two partial writes
                os.ftruncate(fd, size)
                raise
        finally:
            os.close(fd)
