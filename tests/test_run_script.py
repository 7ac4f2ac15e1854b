"""`./run`, called from another directory: a command keeps the caller's directory (its relative paths
are the caller's), and `./run pytest` still runs the project's tests."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "run"


def _set_up() -> bool:
    """Whether `run` would start at once: its environment is built for this pyproject.toml (else it
    would build one, minutes of installs that are not this test's business)."""
    stamp = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()[:16]
    return (ROOT / ".venv" / f".installed-{stamp}").is_file()


pytestmark = pytest.mark.skipif(not _set_up(), reason="the project's .venv is not set up by ./run")


def test_a_command_keeps_the_callers_directory(tmp_path):
    (tmp_path / "mine.txt").write_text("the caller's file")
    r = subprocess.run([str(RUN), "python", "-c", "import os; print(os.getcwd()); print(open('mine.txt').read())"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [str(tmp_path.resolve()), "the caller's file"]


def test_pipe_reads_a_path_relative_to_the_caller(tmp_path):
    r = subprocess.run([str(RUN), "pipe", "inspect", "nowhere"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stderr.strip() == (
        "error: nowhere does not exist; give a run directory (pipe collect --out) or an .mcap file"), r.stderr
    (tmp_path / "nowhere").mkdir()  # now it exists where the caller is, and is no run
    r = subprocess.run([str(RUN), "pipe", "inspect", "nowhere"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "nowhere is not a run directory" in r.stderr, r.stderr


def test_the_tests_run_from_the_project_wherever_run_is_called(tmp_path):
    r = subprocess.run([str(RUN), "pytest", "--collect-only", "-q", "-n", "0", "-p", "no:cacheprovider",
                        "tests/test_digest.py"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.split() == ["tests/test_digest.py:", "3"]  # its three tests, found from the project
