"""The console entry point over a stand-in app: what each way a command ends becomes (the line on
stderr, the exit code, what it says was kept), and the table width of a log. The real commands'
errors are in tests/test_cli_errors.py and tests/test_door_faults.py."""

from __future__ import annotations

import os

import pytest
from cli_helpers import run_cli_streams

from pipeline import cli
from planner.errors import UserError


def ends(monkeypatch, capsys, outcome, *argv: str) -> tuple[int, str, str]:
    """main() with the app ending as `outcome` (an exception to raise or a value to return) for the
    command line `pipe ARGV`: exit code, stdout and stderr."""

    def app(standalone_mode):
        assert standalone_mode is False  # the app's exceptions reach main
        if isinstance(outcome, BaseException):
            raise outcome
        return outcome

    monkeypatch.setattr(cli, "app", app)
    return run_cli_streams(monkeypatch, capsys, *argv)


def test_a_user_error_is_its_line_and_exit_2(monkeypatch, capsys):
    assert ends(monkeypatch, capsys, UserError("no such run: x; check the path"), "inspect", "x") == (
        2, "", "error: no such run: x; check the path\n")


def test_a_failed_write_is_one_line_exit_1_naming_the_file_and_what_the_command_kept(monkeypatch, capsys):
    full = OSError(28, "No space left on device", "/runs/eval/trials.jsonl")
    assert ends(monkeypatch, capsys, full, "eval", "--task", "rod-in-box") == (
        1, "", "error: No space left on device: /runs/eval/trials.jsonl; nothing half-written is left: every "
               "finished trial is kept in trials.jsonl; rerun the same `pipe eval` to run the rest\n")


def test_a_worker_that_died_is_one_line_exit_1_saying_what_was_kept(monkeypatch, capsys):
    from concurrent.futures.process import BrokenProcessPool

    died = BrokenProcessPool("A process in the process pool was terminated abruptly while the future was running")
    assert ends(monkeypatch, capsys, died, "collect", "--task", "rod-in-box") == (
        1, "", "error: a worker process ended abruptly (killed, out of memory, or crashed); nothing half-written is "
               f"left: {cli.KEPT['collect']}\n")


@pytest.mark.parametrize("argv, kept", [
    (("--quiet", "collect", "--out", "r"), cli.KEPT["collect"]),  # the command is the first word, not an option
    (("train", "data"), cli.KEPT["train"]), (("augment",), cli.KEPT["augment"]),
    (("reproduce",), cli.KEPT["reproduce"]), (("view", "x"), cli.KEPT_ELSE), ((), cli.KEPT_ELSE)])
def test_each_stage_says_what_it_kept(monkeypatch, capsys, argv, kept):
    code, _, err = ends(monkeypatch, capsys, OSError("disk gone"), *argv)
    assert code == 1 and err == f"error: disk gone; nothing half-written is left: {kept}\n"


@pytest.mark.parametrize("outcome", [KeyboardInterrupt(), cli.INTERRUPTED])
def test_ctrl_c_is_one_line_exit_130_saying_how_to_resume(monkeypatch, capsys, outcome):
    assert ends(monkeypatch, capsys, outcome, "collect", "--recipe", "small") == (
        130, "", f"error: interrupted; {cli.KEPT['collect']}\n")


class UsageError(Exception):
    """What click's usage errors offer main (typer vendors click)."""

    exit_code = 2

    def format_message(self) -> str:
        return "No such option: --speed"


def test_a_usage_error_is_its_message_and_exit_2(monkeypatch, capsys):
    assert ends(monkeypatch, capsys, UsageError(), "plan", "--speed") == (2, "", "error: No such option: --speed\n")


class Formatted(Exception):
    """A message that looks like click's but carries no exit code: not a usage error."""

    def format_message(self) -> str:
        return "looks like a usage error"


@pytest.mark.parametrize("bug", [ZeroDivisionError("a bug"), Formatted()])
def test_a_bug_keeps_its_traceback(monkeypatch, capsys, bug):
    with pytest.raises(type(bug)):
        ends(monkeypatch, capsys, bug, "train")


@pytest.mark.parametrize("rc, code", [(None, 0), (0, 0), (3, 3), ("done", 0)])
def test_a_command_that_returns_exits_with_its_code(monkeypatch, capsys, rc, code):
    assert ends(monkeypatch, capsys, rc, "inspect", "x") == (code, "", "")


def test_a_log_gets_wide_tables_unless_the_width_is_set(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "")  # so that the test's end restores the width this process had
    monkeypatch.delenv("COLUMNS")
    ends(monkeypatch, capsys, None, "inspect")  # captured: stdout is not a terminal
    assert os.environ["COLUMNS"] == str(cli.LOG_COLUMNS) == "160"
    monkeypatch.setenv("COLUMNS", "100")
    ends(monkeypatch, capsys, None, "inspect")
    assert os.environ["COLUMNS"] == "100"
