"""Crash-safe writing by hand: a file appears whole or not at all, a log line cut by a crash is ended
before the next one, a full disk leaves no cut line and its error names the file, and the staging
folders of processes that no longer run are cleared."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import atomic


def test_a_write_that_fails_leaves_neither_its_file_nor_its_temporary_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "new" / "sub" / "a.json"  # folders made as needed
    with pytest.raises(RuntimeError):
        with atomic.atomic_output(path) as f:
            f.write(b"half")
            raise RuntimeError("killed")
    assert list(path.parent.iterdir()) == []
    atomic.write_json(path, {"a": 1})
    assert path.read_text() == '{\n  "a": 1\n}\n' and list(path.parent.iterdir()) == [path]
    with pytest.raises(KeyboardInterrupt):
        with atomic.atomic_output(path) as f:
            f.write(b"{")
            raise KeyboardInterrupt
    assert path.read_text() == '{\n  "a": 1\n}\n' and list(path.parent.iterdir()) == [path]
    atomic.write_bytes(path, b"new")
    assert path.read_bytes() == b"new"


def test_append_line_ends_a_line_cut_by_a_crash_before_it_appends(tmp_path):
    log = tmp_path / "manifest.jsonl"
    atomic.append_line(log, "one")  # a new file
    atomic.append_line(log, "two\n")  # a line given with its newline gets no second one
    assert log.read_bytes() == b"one\ntwo\n"
    log.write_bytes(log.read_bytes() + b'{"cut')
    atomic.append_line(log, "three")
    assert log.read_bytes() == b'one\ntwo\n{"cut\nthree\n'
    one = tmp_path / "one.jsonl"
    one.write_bytes(b"{")  # a line cut after its first byte
    atomic.append_line(one, "x")
    assert one.read_bytes() == b"{\nx\n"
    empty = tmp_path / "empty.jsonl"
    empty.write_bytes(b"")
    atomic.append_line(empty, "só")
    assert empty.read_bytes() == "só\n".encode()


def _full_after(monkeypatch, room: int) -> None:
    """os.write as on a disk with `room` bytes left: it writes what fits, then fails."""
    real = os.write
    left = [room]

    def write(fd, data):
        if left[0] == 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = real(fd, bytes(data[:left[0]]))
        left[0] -= n
        return n

    monkeypatch.setattr(atomic.os, "write", write)


@pytest.mark.parametrize("room", [0, 1, 5])
def test_a_full_disk_leaves_the_log_as_it_was_and_its_error_names_the_log(tmp_path, monkeypatch, room):
    log = tmp_path / "trials.jsonl"
    atomic.append_line(log, "one")
    _full_after(monkeypatch, room)
    with pytest.raises(OSError) as exc:
        atomic.append_line(log, '{"a long line": "that does not fit"}')
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(log)
    assert log.read_bytes() == b"one\n"


def test_a_write_to_an_open_file_that_fails_names_the_file_and_one_that_names_its_own_keeps_it(tmp_path):
    path = tmp_path / "weights.safetensors"
    with pytest.raises(OSError) as exc:
        with atomic.atomic_output(path):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as f.write on a full disk
    assert exc.value.filename == str(path) and list(tmp_path.iterdir()) == []
    with pytest.raises(OSError) as exc:
        with atomic.atomic_output(path):
            raise FileNotFoundError(errno.ENOENT, "No such file", "other.json")
    assert exc.value.filename == "other.json"
    for named in (False, True):  # a library writing into the staging, with or without the file's name
        with pytest.raises(OSError) as exc:
            with atomic.staged_dir(tmp_path / "export", "exporting") as staging:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), *[str(staging / "a.mcap")] * named)
        assert exc.value.filename == str(tmp_path / "export")


def test_a_staging_folder_is_private_and_those_of_processes_that_no_longer_run_are_cleared(tmp_path):
    out = tmp_path / "export"
    with atomic.staged_dir(tmp_path / "new" / "sub" / "export", "exporting") as staging:  # folders made as needed
        assert staging.parent == tmp_path / "new" / "sub" and staging.is_dir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    # a signal would end it, even where the test runs under nohup
    live = subprocess.Popen([sys.executable, "-c", "import signal, time; signal.signal(signal.SIGHUP, signal.SIG_DFL); "
                             "print('ready', flush=True); time.sleep(60)"], stdout=subprocess.PIPE)
    assert live.stdout.readline() == b"ready\n"
    try:
        kept = [f".export.exporting-{live.pid}", ".export.exporting-x", f".export.other-{dead.pid}"]
        for name in kept + [f".export.exporting-{dead.pid}"]:
            (tmp_path / name).mkdir()
            (tmp_path / name / "bag.mcap").write_bytes(b"")  # what a SIGKILL leaves: a folder with files
        mine = tmp_path / f".export.exporting-{os.getpid()}"
        mine.mkdir()
        (mine / "left").write_text("by an earlier attempt of this process")
        with atomic.staged_dir(out, "exporting") as staging:
            assert staging == mine and list(staging.iterdir()) == []  # begun afresh
            assert sorted(p.name for p in tmp_path.iterdir() if p.name != "new") == sorted(kept + [mine.name])
            (staging / "part").write_text("x")
        assert not mine.exists()
        with pytest.raises(RuntimeError):
            with atomic.staged_dir(out, "exporting") as staging:
                (staging / "part").write_text("x")
                raise RuntimeError("failed")
        assert sorted(p.name for p in tmp_path.iterdir() if p.name != "new") == sorted(kept)
        assert live.poll() is None  # asked whether it runs, not signalled
    finally:
        live.kill()
        live.communicate()


def test_fsync_tree_reaches_every_file_of_a_nested_tree(tmp_path, monkeypatch):
    for rel in ("a", "d/b", "d/e/c"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(rel)
    synced = []
    real = atomic.fsync_file
    monkeypatch.setattr(atomic, "fsync_file", lambda p: (synced.append(p), real(p)))
    atomic.fsync_tree(tmp_path)
    assert sorted(synced) == [tmp_path / "a", tmp_path / "d/b", tmp_path / "d/e/c"]


def test_the_nearest_existing_folder_is_where_a_new_path_would_be_made(tmp_path):
    (tmp_path / "a").mkdir()
    assert atomic.nearest_existing(tmp_path / "a" / "new" / "deeper" / "x.rrd") == tmp_path / "a"
    assert atomic.nearest_existing(tmp_path / "a") == tmp_path / "a"  # an existing path is its own
    root = Path(tmp_path.anchor)
    assert atomic.nearest_existing(root) == root


def test_a_new_log_gets_the_usual_file_mode(tmp_path):
    umask = os.umask(0)
    os.umask(umask)
    atomic.append_line(tmp_path / "manifest.jsonl", "one")
    assert (tmp_path / "manifest.jsonl").stat().st_mode & 0o777 == 0o644 & ~umask


def test_a_temporary_that_cannot_be_made_is_the_error_reported_and_the_old_file_is_kept(tmp_path, monkeypatch):
    path = tmp_path / "run.json"
    path.write_text("old")

    def no_room(file, mode="r", *args, **kwargs):  # the temporary's open, on a full disk
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(file))

    monkeypatch.setattr(atomic, "open", no_room, raising=False)  # the module's name for the builtin
    with pytest.raises(OSError) as exc:  # not a FileNotFoundError from taking back a temporary that never was
        atomic.write_json(path, {"a": 1})
    assert exc.value.errno == errno.ENOSPC
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]


def test_a_staging_folder_of_another_users_process_is_left_alone(tmp_path, monkeypatch):
    other = 999_999_999  # no such process here; os.kill says it is another user's

    def kill(pid, sig):
        if pid == other:
            raise PermissionError(errno.EPERM, "Operation not permitted")
        raise ProcessLookupError(errno.ESRCH, "No such process")

    theirs = tmp_path / f".export.exporting-{other}"
    theirs.mkdir()
    monkeypatch.setattr(os, "kill", kill)
    with atomic.staged_dir(tmp_path / "export", "exporting"):
        assert theirs.is_dir()
    assert theirs.is_dir()
