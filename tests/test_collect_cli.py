"""Bad input to `pipe collect`, `pipe inspect` and `pipe doctor`: one line on stderr, exit code 2,
no traceback, and a run that already exists is left exactly as it was."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import write_recipe

from run_helpers import snapshot

PIPE = str(Path(sys.executable).with_name("pipe"))
TASK = "rod-in-box"
RECIPE = """\
name = "tiny"
[collect]
methods = ["analytical-only"]
planner = { timeout_s = 60.0, max_expansions = 50, params_per_skill = 3 }
"""
RAY_TIMEOUT_S = 20  # an unreachable cluster must fail fast, not retry for minutes


def pipe(*args: str | Path, timeout: float = 60) -> subprocess.CompletedProcess:
    # own session: on a timeout the whole group goes (ray may start helpers)
    proc = subprocess.Popen([PIPE, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"`pipe {' '.join(map(str, args))}` did not finish within {timeout} s")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.fixture(scope="module")
def recipe(tmp_path_factory) -> Path:
    return write_recipe(tmp_path_factory, RECIPE)


@pytest.fixture(scope="module")
def run(tmp_path_factory, recipe: Path) -> Path:
    run = tmp_path_factory.mktemp("existing") / "run"
    r = pipe("collect", "--task", TASK, "--episodes", "1", "--out", run, "--recipe", recipe, "--quiet", timeout=180)
    assert r.returncode == 0, r.stderr
    return run


def collect_args(out: Path, recipe: Path, *, episodes: str = "1", extra: tuple[str, ...] = ()) -> list:
    return ["collect", "--task", TASK, "--episodes", episodes, "--out", out, "--recipe", recipe, "--quiet", *extra]


# name -> (arguments given the run and recipe, words the error line must contain)
BAD_CALLS = {
    "run-is-a-file": (lambda run, rc: collect_args(run / "manifest.jsonl", rc), "is a file"),
    "zero-episodes": (lambda run, rc: collect_args(run, rc, episodes="0"), "--episodes"),
    "negative-episodes": (lambda run, rc: collect_args(run, rc, episodes="-2"), "--episodes"),
    "unknown-executor": (lambda run, rc: collect_args(run, rc, extra=("--executor", "dask")), "unknown executor"),
    "zero-workers": (lambda run, rc: collect_args(run, rc, extra=("--workers", "0")), "--workers"),
    "unknown-task": (lambda run, rc: ["collect", "--task", "rod-in-sock", "--episodes", "1", "--out", run],
                     "rod-in-sock"),
    "missing-recipe": (lambda run, rc: collect_args(run, rc.with_name("nope.toml")), "not found"),
    "other-seed": (lambda run, rc: collect_args(run, rc, extra=("--seed", "7")), "seed"),
    "inspect-missing": (lambda run, rc: ["inspect", run / "nope"], "does not exist"),
    "inspect-not-episode": (lambda run, rc: ["inspect", run / "run.json"], "neither"),
    "inspect-not-run": (lambda run, rc: ["inspect", run.parent], "not a run directory"),
    "doctor-missing": (lambda run, rc: ["doctor", run / "nope"], "does not exist"),
    "doctor-file": (lambda run, rc: ["doctor", run / "manifest.jsonl"], "is a file"),
    "doctor-not-run": (lambda run, rc: ["doctor", run.parent], "not a run directory"),
}


def assert_one_line_error(r: subprocess.CompletedProcess, words: str) -> None:
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    assert words in lines[0], lines[0]


@pytest.mark.parametrize("name", list(BAD_CALLS))
def test_bad_input_is_one_line_exit_2_and_run_untouched(run: Path, recipe: Path, name: str) -> None:
    make_args, words = BAD_CALLS[name]
    before = snapshot(run.parent)
    assert_one_line_error(pipe(*make_args(run, recipe)), words)
    assert snapshot(run.parent) == before


def test_bad_input_creates_no_new_run(tmp_path: Path, recipe: Path) -> None:
    out = tmp_path / "new"
    assert_one_line_error(pipe(*collect_args(out, recipe, episodes="0")), "--episodes")
    assert_one_line_error(pipe(*collect_args(out, recipe, extra=("--executor", "dask"))), "unknown executor")
    assert not out.exists()


def test_unreachable_ray_address_is_one_line_exit_2(run: Path, recipe: Path) -> None:
    # with ray installed: a cluster that is not there; without it: the hint to install the extra
    before = snapshot(run.parent)
    args = collect_args(run, recipe, extra=("--executor", "ray", "--ray-address", "127.0.0.1:9"))
    assert_one_line_error(pipe(*args, timeout=RAY_TIMEOUT_S), "ray")
    assert snapshot(run.parent) == before


def test_a_run_holding_more_episodes_than_asked_says_so(run: Path, recipe: Path, tmp_path: Path) -> None:
    import shutil

    grown = Path(shutil.copytree(run, tmp_path / "run"))
    assert pipe(*collect_args(grown, recipe, episodes="2")).returncode == 0
    before = snapshot(grown)
    r = pipe(*collect_args(grown, recipe, episodes="1"))
    assert r.returncode == 0, r.stderr
    assert f"{grown} holds 2 episodes, more than --episodes 1; the table counts them all" in " ".join(r.stdout.split())
    assert snapshot(grown) == before  # a run only grows: nothing collected, nothing removed
