"""A stage stopped part-way, by a failed write (a full disk) or by Ctrl-C: one line saying what was kept
and how to resume (exit 1 for the disk, 130 for Ctrl-C), no traceback, nothing half-written, and every
finished episode or trial recorded."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from cli_helpers import assert_one_line, run_cli
from pool_jobs import finish_or_interrupt
from test_door import make_run
from test_door_eval import eval_args
from test_results import fake_eval
from test_view import make_episode

from pipeline import atomic
from pipeline.collect import runner as collect_runner
from pipeline.evaluate import runner as eval_runner
from pipeline.executors import run_jobs
from pipeline.runs.manifest import MANIFEST
from pipeline.runs.schemas import episode_file
from pipeline.runs.trials import TRIALS

TASK = "rod-in-box"


def no_space(path) -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def fake_collect(monkeypatch, fail_at: int | None = None, fail=None) -> list[int]:
    """collect's episode job without the world: a real episode file per index; at `fail_at` the
    job starts writing its file and then `fail()` is raised."""
    done = []

    def job(spec):
        path = Path(spec.run_dir) / episode_file(spec.index)
        if spec.index == fail_at:
            with atomic.atomic_output(path) as f:
                f.write(b"half an episode")
                raise fail(path)
        sha = make_episode(path, spec.task, seed=spec.index)
        done.append(spec.index)
        return {"episode": spec.index, "file": episode_file(spec.index), "task": spec.task, "seed": spec.seed,
                "planner": spec.method, "n_transitions": 2, "plan_found": True, "goal_reached": False,
                "sha256": sha}

    monkeypatch.setattr(collect_runner, "collect_episode", job)
    return done


def collect_args(run: Path) -> list[str]:
    return ["collect", "--task", TASK, "--episodes", "3", "--out", str(run), "--quiet"]


def listed(run: Path) -> list[int]:
    return [json.loads(x)["episode"] for x in (run / MANIFEST).read_text().splitlines()]


@pytest.mark.parametrize(("fail", "code", "words"), [
    (no_space, 1, ("No space left on device", "manifest.jsonl", "rerun the same `pipe collect`")),
    (lambda path: KeyboardInterrupt(), 130, ("interrupted", "manifest.jsonl", "rerun the same `pipe collect`")),
])
def test_collect_stopped_part_way_keeps_what_finished_and_resumes(tmp_path, monkeypatch, capsys, fail, code, words):
    run = tmp_path / "RUN"
    fake_collect(monkeypatch, fail_at=1, fail=fail)
    got, text = run_cli(monkeypatch, capsys, *collect_args(run))
    assert_one_line(got, text, code, *words)
    assert listed(run) == [0]  # the finished episode is recorded
    assert sorted(p.name for p in (run / "episodes").iterdir()) == ["episode_000000.mcap"]  # nothing half-written
    done = fake_collect(monkeypatch)
    got, text = run_cli(monkeypatch, capsys, *collect_args(run))
    assert got == 0, text
    assert done == [1, 2] and sorted(listed(run)) == [0, 1, 2]


def test_a_full_disk_while_appending_trials_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    req, _, _ = fake_eval(tmp_path, monkeypatch)
    real = eval_runner.append_trial
    calls = []

    def append(out, trial):
        calls.append(trial)
        if len(calls) == 2:
            raise no_space(Path(out) / TRIALS)
        real(out, trial)

    monkeypatch.setattr(eval_runner, "append_trial", append)
    code, text = run_cli(monkeypatch, capsys, *eval_args(req))
    assert_one_line(code, text, 1, "No space left on device", TRIALS, "rerun the same `pipe eval`")
    assert len((req.out / TRIALS).read_text().splitlines()) == 1


def test_ctrl_c_during_eval_keeps_every_finished_trial(tmp_path, monkeypatch, capsys):
    req, _, _ = fake_eval(tmp_path, monkeypatch)
    fake = eval_runner.run_trial
    n = []

    def trial(spec):
        n.append(spec)
        if len(n) == 3:
            raise KeyboardInterrupt
        return fake(spec)

    monkeypatch.setattr(eval_runner, "run_trial", trial)
    code, text = run_cli(monkeypatch, capsys, *eval_args(req))
    assert_one_line(code, text, 130, "interrupted", TRIALS, "rerun the same `pipe eval`")
    assert len((req.out / TRIALS).read_text().splitlines()) == 2


def test_a_full_disk_while_writing_tables_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    from pipeline.augment import tables

    run = make_run(tmp_path / "RUN", 4)

    def full(df, path):
        raise no_space(path)

    monkeypatch.setattr(tables, "write_parquet", full)
    code, text = run_cli(monkeypatch, capsys, "augment", str(run), "--out", str(tmp_path / "DATA"), "--n-noise", "1",
                         "--quiet")
    assert_one_line(code, text, 1, "No space left on device", "dataset.json", "rerun `pipe augment`")
    assert not (tmp_path / "DATA" / tables.DATASET_FILE).exists()


def test_a_pool_hands_over_jobs_that_finish_after_an_interrupt():
    # job "slow" is still running when the interrupt arrives; it finishes and must still be handed over
    specs = [("fast", 0.0), ("slow", 1.5), ("interrupt", 0.2)]
    got = []
    with pytest.raises(KeyboardInterrupt):
        for i, name in run_jobs(finish_or_interrupt, specs, workers=2):
            got.append(name)
    assert sorted(got) == ["fast", "slow"]


DRIVER = """
import sys
import pool_jobs
from pipeline.collect import runner
runner.collect_episode = pool_jobs.slow_fake_episode
from pipeline.cli import main
sys.argv = ["pipe", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize("to", ["process", "group"])
def test_a_real_ctrl_c_with_two_workers_records_every_finished_episode(tmp_path, to):
    # a real SIGINT, to the main process or (as a terminal's Ctrl-C) to it and its workers
    import signal
    import subprocess
    import sys
    import time

    from pipeline.runs.run_dir import files_on_disk

    run = tmp_path / "RUN"
    tests = Path(__file__).resolve().parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tests.parent), str(tests)]))
    args = [sys.executable, "-c", DRIVER, "collect", "--task", TASK, "--episodes", "40", "--workers", "2",
            "--out", str(run), "--quiet"]
    # the signal comes once the 4 quick episodes are listed; the rest take 3 s each, so it finds both
    # workers busy with one, and the pool's queue holding more for them, which must not start.
    # The command starts with SIGINT at its default, as a shell starts it: a process that ignores
    # SIGINT passes that on to its children, and a pytest worker may have come to ignore it
    p = subprocess.Popen(args, env=dict(env, FAKE_EPISODE_TAIL_S="3"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((run / MANIFEST).is_file() and len(listed(run)) >= 4):
        time.sleep(0.05)
    assert p.poll() is None, p.communicate()
    before = len(listed(run))
    if to == "group":
        os.killpg(p.pid, signal.SIGINT)
    else:
        p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, (out, err)
    assert_one_line(p.returncode, err.strip(), 130, "interrupted", "manifest.jsonl", "rerun the same `pipe collect`")
    on_disk = {f.relative_to(run).as_posix() for f in files_on_disk(run)}
    recorded = {json.loads(x)["file"] for x in (run / MANIFEST).read_text().splitlines()}
    assert on_disk == recorded  # every finished episode recorded, none unlisted
    # the two running then (and one that finished between the count and the signal, which the next
    # one replaced); none started after the signal (the pool's queue for the workers held three more)
    assert before <= len(recorded) <= before + 3
    again = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert sorted(listed(run)) == list(range(40))


def _ctrl_c_while_running(folder: Path, jobs: list[tuple[str, float]], running: tuple[str, ...]) -> list[str]:
    """Run `jobs` (name, seconds) on 2 workers, each leaving a file named after it in `folder` as it
    starts; a Ctrl-C lands while the first result is recorded, once the `running` jobs have started.
    The names handed over."""
    import time

    from pool_jobs import mark_then_finish

    from pipeline.executors import hand_over

    got = []

    def record(i, name):
        got.append(name)
        if len(got) == 1:
            deadline = time.monotonic() + 60
            while not all((folder / n).exists() for n in running) and time.monotonic() < deadline:
                time.sleep(0.01)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        hand_over(run_jobs(mark_then_finish, [(name, delay, str(folder)) for name, delay in jobs], workers=2), record)
    return got


def test_a_real_ctrl_c_while_a_result_is_recorded_waits_until_the_record_is_whole(tmp_path):
    # the signal itself (not a KeyboardInterrupt raised by hand), as a terminal's Ctrl-C delivers it,
    # in the middle of recording the first result: a record cut there would leave an episode's file
    # without its manifest line
    import signal
    import time

    from pool_jobs import mark_then_finish

    from pipeline.executors import hand_over

    got, whole = [], []

    def record(i, name):
        got.append(name)
        if len(got) == 1:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.3)  # the rest of the record
        whole.append(name)

    jobs = [("fast", 0.0), ("slow", 1.0), ("queued", 0.0), ("queued too", 0.0), ("last", 0.0)]
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # a pytest worker may ignore SIGINT
    try:
        with pytest.raises(KeyboardInterrupt):
            hand_over(run_jobs(mark_then_finish, [(n, d, str(tmp_path)) for n, d in jobs], workers=2), record)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # Python's handler is back
    finally:
        signal.signal(signal.SIGINT, previous)
    assert got == whole and got[0] == "fast"  # every record made whole, the interrupted one among them
    assert sorted(got) == sorted(p.name for p in tmp_path.iterdir())  # every job that ran handed over


def test_recording_leaves_an_ignored_ctrl_c_ignored_and_runs_outside_the_main_thread():
    # where SIGINT is ignored (a job started in the background) it stays so; outside the main thread
    # no handler can be set, and none is needed (signals reach the main thread only)
    import signal
    import threading

    from pipeline.executors import hand_over

    got: list = []
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        hand_over(run_jobs(abs, [-1, -2]), lambda i, r: got.append(r))
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
    errors: list = []
    thread = threading.Thread(target=lambda: _catching(errors, hand_over, run_jobs(abs, [-3]),
                                                       lambda i, r: got.append(r)))
    thread.start()
    thread.join()
    assert errors == [] and got == [1, 2, 3]


def _catching(errors: list, fn, *args) -> None:
    try:
        fn(*args)
    except BaseException as e:  # noqa: BLE001 - handed to the test's thread
        errors.append(e)


def test_after_a_ctrl_c_no_job_starts_not_even_those_queued_for_the_workers(tmp_path):
    # the interrupt lands while both workers run a slow job; the pool has already queued the next
    # jobs for its workers (where cancel() cannot reach them): they must not start
    got = _ctrl_c_while_running(tmp_path, [("fast", 0.0), ("slow", 1.0), ("slower", 1.0), ("queued", 0.0),
                                           ("queued too", 0.0), ("last", 0.0)], running=("slow", "slower"))
    assert sorted(got) == sorted(p.name for p in tmp_path.iterdir()) == ["fast", "slow", "slower"]


def test_a_ctrl_c_inside_the_recording_still_hands_over_the_running_jobs(tmp_path):
    # the interrupt lands while the first result is being recorded, not while the pool waits, and
    # once "slow" runs in the other worker
    got = _ctrl_c_while_running(tmp_path, [("fast", 0.0), ("slow", 1.5), ("later", 0.0), ("last", 0.0),
                                           ("more", 0.0), ("most", 0.0)], running=("slow",))
    started = sorted(p.name for p in tmp_path.iterdir())
    # none lost, none twice, and none that had not started by the interrupt started after it
    assert got[0] == "fast" and "slow" in got and sorted(got) == started
