"""--out, checked at parsing (pipeline.commands.options.check_out_dir): a directory the command may
write, or one it may make, and never a file, the current directory or another stage's directory."""

from __future__ import annotations

import os

import pytest
import typer

from pipeline.commands.options import NAME_MAX, check_out_dir


def refusal(path, kind=None) -> str:
    with pytest.raises(typer.BadParameter) as e:
        check_out_dir(path, kind)
    return str(e.value)


def test_a_new_or_empty_directory_is_taken_as_given(tmp_path):
    assert check_out_dir(None) is None
    assert check_out_dir(tmp_path) == tmp_path
    assert check_out_dir(tmp_path / "new" / "deeper", "run") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checking makes nothing


def test_a_name_longer_than_file_systems_allow_is_refused_wherever_it_is(tmp_path):
    assert check_out_dir(tmp_path / ("a" * NAME_MAX) / "b")  # 255 bytes: the longest name there is
    assert refusal(tmp_path / ("a" * (NAME_MAX + 1)) / "b").endswith(
        f"has a name of {NAME_MAX + 1} bytes, more than file systems allow ({NAME_MAX}); choose a shorter --out")
    assert "has a name of 256 bytes" in refusal(tmp_path / "b" / ("a" * 256))
    assert "has a name of 256 bytes" in refusal(tmp_path / ("é" * 128))  # bytes, not characters


def test_the_current_directory_is_refused_also_as_an_empty_option(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert refusal(".") == ". is the current directory; give a directory of the stage's own, e.g. --out out/NAME"
    assert refusal("").startswith("(empty) is the current directory")
    assert check_out_dir("sub") == "sub"


def test_a_file_or_a_path_under_a_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    assert refusal(tmp_path / "f") == f"{tmp_path / 'f'} is a file, not a directory; choose another --out"
    assert refusal(tmp_path / "f" / "run") == (f"{tmp_path / 'f' / 'run'} lies under {tmp_path / 'f'}, which is a "
                                               "file; choose another --out")


def test_a_link_to_nothing_is_refused_and_a_link_to_a_directory_taken(tmp_path):
    (tmp_path / "dangling").symlink_to(tmp_path / "gone")
    assert "is a symbolic link to nothing (or to itself)" in refusal(tmp_path / "dangling")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    assert "is a symbolic link to nothing (or to itself)" in refusal(tmp_path / "loop")
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    assert check_out_dir(tmp_path / "link", "run") == tmp_path / "link"


def test_another_stages_directory_is_refused_only_when_the_stage_says_what_it_writes(tmp_path):
    run = tmp_path / "RUN"
    run.mkdir()
    (run / "manifest.jsonl").write_text("")
    assert refusal(run, "evaluation") == (f"{run} is a run directory (manifest.jsonl), not an evaluation one; "
                                          "choose another --out")
    assert check_out_dir(run, "run") == run  # its own kind: a resume
    assert check_out_dir(run) == run  # a command that writes no stage's files


def test_a_reproduction_is_refused_a_stages_directory_and_a_folder_of_runs(tmp_path):
    out = tmp_path / "out"
    for stage, marker in [("runs/rod-in-box", "run.json"), ("data", "dataset.json"), ("mdes", "metrics.json"),
                          ("eval", "trials.jsonl")]:
        (out / stage).mkdir(parents=True)
        (out / stage / marker).write_text("")
    assert check_out_dir(out, "reproduction") == out  # its own output: a resume
    assert refusal(out / "data", "reproduction") == (f"{out / 'data'} is a dataset directory (dataset.json), not a "
                                                     "reproduction's output; choose another --out")
    assert refusal(out / "eval", "reproduction").startswith(f"{out / 'eval'} is an evaluation directory (trials.jsonl)")
    assert refusal(out / "runs", "reproduction") == (f"{out / 'runs'} holds run directories (rod-in-box/), not a "
                                                     "reproduction's output, which keeps its runs in runs/<task>/; "
                                                     "choose another --out")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "notes.txt").write_text("x")
    assert check_out_dir(tmp_path / "notes", "reproduction") == tmp_path / "notes"  # a folder of the user's own


@pytest.mark.parametrize("command", ["reproduce", "learning-curve"])
def test_reproduce_and_the_learning_curve_refuse_a_stages_directory_before_writing(tmp_path, monkeypatch, capsys,
                                                                                   command):
    from cli_helpers import assert_one_line, run_cli

    data = tmp_path / "data"
    data.mkdir()
    (data / "dataset.json").write_text("{}")
    code, text = run_cli(monkeypatch, capsys, command, "--recipe", "small", "--out", str(data), "--quiet")
    assert_one_line(code, text, 2, "--out", "is a dataset directory (dataset.json)")
    assert sorted(p.name for p in data.iterdir()) == ["dataset.json"]


def test_a_directory_that_cannot_be_written_is_refused(tmp_path, monkeypatch):
    asked = []

    def access(path, mode):
        asked.append((str(path), mode))
        return False

    monkeypatch.setattr(os, "access", access)
    assert refusal(tmp_path / "new" / "run") == (f"{tmp_path} is not writable; choose another --out or fix its "
                                                 "permissions")
    assert asked == [(str(tmp_path), os.W_OK | os.X_OK)]  # the nearest existing parent: a new folder goes in it
