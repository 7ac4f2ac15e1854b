"""One writer per output directory: a run into a directory another run is writing is refused with one
line before it touches anything, and the hold ends with the process that held it, however it ends."""

from __future__ import annotations

import subprocess
import sys

import pytest
from cli_helpers import run_cli
from test_door import make_run, one_line_exit_2
from test_door_eval import eval_args
from test_results import fake_eval

from pipeline.sole_writer import DirectoryInUse, sole_writer
from planner.errors import UserError


def test_a_held_directory_refuses_a_second_writer(tmp_path):
    out = tmp_path / "OUT"
    with sole_writer(out):
        (out / "made").write_text("x")
        with pytest.raises(DirectoryInUse, match=f"{out} is being written by another pipe run"):
            with sole_writer(out):
                pass
    with sole_writer(out):  # free again once the first writer is done
        pass
    assert (out / "made").read_text() == "x"


def test_a_run_refused_before_it_wrote_leaves_no_directory_behind(tmp_path):
    with pytest.raises(UserError):
        with sole_writer(tmp_path / "new" / "out"):
            raise UserError("a bad input found inside the stage")
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(UserError):
        with sole_writer(kept):
            raise UserError("refused")
    assert kept.is_dir()  # a directory the run did not make stays


def test_a_file_is_not_held_as_a_directory(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(UserError, match="is a file, not a directory"):
        with sole_writer(tmp_path / "f"):
            pass


def test_the_hold_ends_with_the_process_that_held_it(tmp_path):
    out = tmp_path / "OUT"
    code = ("import sys, time\nfrom pathlib import Path\nfrom pipeline.sole_writer import sole_writer\n"
            "with sole_writer(Path(sys.argv[1])):\n    print('held', flush=True)\n    time.sleep(120)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DirectoryInUse):
            with sole_writer(out):
                pass
    finally:
        holder.kill()  # killed, not stopped: no clean-up of its own runs
        holder.wait()
        holder.stdout.close()
    with sole_writer(out):  # no stale lock
        pass


def test_eval_into_a_directory_being_written_is_refused_and_runs_nothing(tmp_path, monkeypatch, capsys):
    req, ran, _ = fake_eval(tmp_path, monkeypatch)
    with sole_writer(req.out):
        code, text = run_cli(monkeypatch, capsys, *eval_args(req))
    one_line_exit_2(code, text, str(req.out), "another pipe run", "choose another --out")
    assert ran == [] and not req.out.exists()  # the holder made it, and removed it still empty


def test_collect_into_a_run_being_written_is_refused_untouched(tmp_path, monkeypatch, capsys):
    run = make_run(tmp_path / "run")
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    with sole_writer(run):
        code, text = run_cli(monkeypatch, capsys, "collect", "--task", "rod-in-box", "--episodes", "4",
                             "--out", str(run), "--quiet")
    one_line_exit_2(code, text, str(run), "another pipe run")
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before


def test_doctor_repair_waits_for_no_writer(tmp_path, monkeypatch, capsys):
    run = make_run(tmp_path / "run")
    manifest = (run / "manifest.jsonl").read_bytes()
    with sole_writer(run):
        code, text = run_cli(monkeypatch, capsys, "doctor", str(run), "--repair")
        one_line_exit_2(code, text, str(run), "another pipe run")
        code, text = run_cli(monkeypatch, capsys, "doctor", str(run))  # a check only reads: it runs
        assert "another pipe run" not in text and code != 2
    assert (run / "manifest.jsonl").read_bytes() == manifest


@pytest.mark.parametrize("stage", ["augment", "train", "reproduce", "reproduce-rounds", "learning-curve"])
def test_every_writing_stage_holds_its_directory(tmp_path, stage):
    from pipeline.augment.config import AugmentConfig
    from pipeline.augment.tables import build_tables
    from pipeline.curve import CurveRequest, learning_curve
    from pipeline.recipe import load_recipe
    from pipeline.reproduce import reproduce
    from pipeline.rounds import reproduce_rounds
    from pipeline.train.trainer import train_all

    out = tmp_path / "OUT"
    run = {"augment": lambda: build_tables([], out, AugmentConfig(seed=0, n_noise=1)),
           "train": lambda: train_all(tmp_path / "no-data", out),
           "reproduce": lambda: reproduce(load_recipe("small"), out),
           "reproduce-rounds": lambda: reproduce_rounds(load_recipe("small"), out, 2),
           "learning-curve": lambda: learning_curve(CurveRequest(load_recipe("small"), out, "0.5,1", ("ours",)))}[stage]
    with sole_writer(out):
        with pytest.raises(DirectoryInUse):
            run()
    assert not out.exists()  # the holder made it, and removed it still empty: the stage wrote nothing
