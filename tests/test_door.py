"""Everything checked at the door: bad arguments refused at parsing, manifest paths that stay inside
their run, augment verifying every episode before it reads one, and MDE directories that cannot
load NaN scalers or leave a task's pair out."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line, run_cli, run_cli_streams
from test_view import make_episode, make_mdes

from pipeline.augment.runs import load_runs
from pipeline.augment.source import DatasetError
from pipeline.runs.manifest import MANIFEST, RunError, read_manifest
from pipeline.runs.run_dir import RUN_INFO, verify_run
from planner.constants import SCHEMA_VERSION
from planner.mde import MDE, MDELoadError, MDESet

TASK = "rod-in-box"


def one_line_exit_2(code: int, text: str, *words: str) -> str:
    return assert_one_line(code, text, 2, *words)


# --------------------------------------------------------------------------- arguments


def _calls(tmp: Path) -> dict[str, tuple[list[str], tuple[str, ...]]]:
    a_file = tmp / "a-file"
    a_file.write_text("x")
    missing = str(tmp / "nothing-here")
    coll = ["collect", "--task", TASK, "--episodes", "1", "--quiet"]
    ev = ["eval", "--task", TASK, "--mdes", missing, "--quiet"]
    return {
        "collect-seed": ([*coll, "--out", str(tmp / "r"), "--seed", "-1"], ("--seed",)),
        "eval-seed": ([*ev, "--trials", "1", "--out", str(tmp / "e"), "--seed", "-1"], ("--seed",)),
        "plan-seed": (["plan", "--task", TASK, "--seed", "-1"], ("--seed",)),
        "world-seed": (["world", "run", "--task", TASK, "--seed", "-1"], ("--seed",)),
        "augment-seed": (["augment", missing, "--out", str(tmp / "d"), "--seed", "-1"], ("--seed",)),
        "train-seed": (["train", missing, "--out", str(tmp / "m"), "--seed", "-1"], ("--seed",)),
        "eval-trials-0": ([*ev, "--trials", "0", "--out", str(tmp / "e")], ("--trials",)),
        "eval-trials-huge": ([*ev, "--trials", str(10**30), "--out", str(tmp / "e")], ("--trials", "less than or equal to 10000000")),
        "collect-episodes-huge": (["collect", "--task", TASK, "--episodes", str(10**7 + 1), "--quiet", "--out",
                                   str(tmp / "r")], ("--episodes", "less than or equal to 10000000")),
        "eval-workers-0": ([*ev, "--trials", "1", "--workers", "0", "--out", str(tmp / "e")], ("--workers",)),
        "reproduce-workers-0": (["reproduce", "--workers", "0", "--out", str(tmp / "x")], ("--workers",)),
        "train-max-epochs-neg": (["train", missing, "--out", str(tmp / "m"), "--max-epochs", "-1"], ("--max-epochs",)),
        "train-max-epochs-0": (["train", missing, "--out", str(tmp / "m"), "--max-epochs", "0"], ("--max-epochs",)),
        "train-patience-neg": (["train", missing, "--out", str(tmp / "m"), "--patience", "-1"], ("--patience",)),
        "plan-expansions-0": (["plan", "--task", TASK, "--seed", "0", "--max-expansions", "0"], ("--max-expansions",)),
        "augment-out-file": (["augment", missing, "--out", str(a_file)], ("--out", "is a file")),
        "train-out-file": (["train", missing, "--out", str(a_file)], ("--out", "is a file")),
        "eval-out-file": ([*ev, "--trials", "1", "--out", str(a_file)], ("--out", "is a file")),
        "collect-out-under-file": ([*coll, "--out", str(a_file / "run")], ("--out", "which is a file")),
        "train-out-under-file": (["train", missing, "--out", str(a_file / "m")], ("--out", "which is a file")),
    }


CALL_NAMES = [
    "collect-seed", "eval-seed", "plan-seed", "world-seed", "augment-seed", "train-seed", "eval-trials-0",
    "eval-trials-huge", "collect-episodes-huge",
    "eval-workers-0", "reproduce-workers-0", "train-max-epochs-neg", "train-max-epochs-0", "train-patience-neg",
    "plan-expansions-0", "augment-out-file", "train-out-file", "eval-out-file",
    "collect-out-under-file", "train-out-under-file",
]


@pytest.mark.parametrize("name", CALL_NAMES)
def test_bad_argument_is_refused_at_parsing(tmp_path, monkeypatch, capsys, name):
    args, words = _calls(tmp_path)[name]
    before = sorted(p.name for p in tmp_path.iterdir())
    code, text = run_cli(monkeypatch, capsys, *args)
    one_line_exit_2(code, text, *words)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_unwritable_out_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    # root may write anywhere, so the permission answer is what the check is given
    from pipeline.commands import options

    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr(options.os, "access", lambda p, mode: Path(p) != locked)
    code, text = run_cli(monkeypatch, capsys, "train", str(tmp_path / "nothing"), "--out", str(locked / "mdes"))
    one_line_exit_2(code, text, "--out", "not writable")


# --------------------------------------------------------------------------- runs


def make_run(run: Path, n: int = 3) -> Path:
    (run / "episodes").mkdir(parents=True)
    lines = []
    for i in range(n):
        f = f"episodes/episode_{i:06d}.mcap"
        sha = make_episode(run / f, TASK, seed=i)
        lines.append({"episode": i, "file": f, "task": TASK, "seed": i, "planner": "ours",
                      "n_transitions": 2, "plan_found": True, "goal_reached": False, "sha256": sha})
    write_lines(run, lines)
    (run / RUN_INFO).write_text(json.dumps({"schema_version": SCHEMA_VERSION, "task": TASK, "seed": 0}))
    return run


def write_lines(run: Path, lines: list) -> None:
    (run / MANIFEST).write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in lines))


def lines_of(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / MANIFEST).read_text().splitlines()]


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("base") / "run")


@pytest.fixture
def run(base_run, tmp_path) -> Path:
    return Path(shutil.copytree(base_run, tmp_path / "run"))


def _escape(run: Path, how: str) -> Path:
    """Episode 1's line points outside the run at a victim file; returns the victim."""
    victim = run.parent / "victim.mcap"
    shutil.copy(run / "episodes" / "episode_000001.mcap", victim)
    lines = lines_of(run)
    lines[1]["file"] = {"dotdot": "../victim.mcap", "absolute": str(victim),
                        "inner-dotdot": "episodes/../../victim.mcap"}[how]
    write_lines(run, lines)
    return victim


@pytest.mark.parametrize("how", ["dotdot", "absolute", "inner-dotdot"])
def test_collect_resume_never_moves_or_reads_a_file_outside_the_run(run, how):
    victim = _escape(run, how)
    before, manifest_before = victim.read_bytes(), (run / MANIFEST).read_bytes()
    with pytest.raises(RunError, match="line 2: field 'file'"):
        verify_run(run)  # what `pipe collect` does first when it resumes
    assert victim.read_bytes() == before and not (run / "broken").exists()
    assert (run / MANIFEST).read_bytes() == manifest_before


def test_collect_cli_refuses_an_escaping_line(run, monkeypatch, capsys, tmp_path):
    from pipeline.runs.run_dir import write_identity
    from pipeline.collect.runner import CollectRequest
    from pipeline.recipe import load_recipe

    recipe = tmp_path / "tiny.toml"
    recipe.write_text('name = "tiny"\n[collect]\nmethods = ["analytical-only"]\n'
                      'planner = { timeout_s = 5.0, max_expansions = 5, params_per_skill = 2 }\n')
    rec = load_recipe(str(recipe))
    req = CollectRequest(run_dir=run, task=TASK, episodes=3, config=rec.collect, recipe_name=rec.name)
    write_identity(run, req.identity())
    victim = _escape(run, "dotdot")
    before = victim.read_bytes()
    code, text = run_cli(monkeypatch, capsys, "collect", "--task", TASK, "--episodes", "3", "--out", str(run),
                         "--recipe", str(recipe), "--quiet")
    one_line_exit_2(code, text, "manifest.jsonl line 2", "'file'")
    assert victim.read_bytes() == before and not (run / "broken").exists()


def test_the_schema_leaves_escaping_lines_to_no_reader(run):
    _escape(run, "dotdot")
    entries, bad = read_manifest(run)  # inspect, view and export-bag read through this
    assert [e["episode"] for e in entries] == [0, 2] and bad == 1


def _refused_by_augment(run: Path, *words: str) -> str:
    with pytest.raises(DatasetError) as e:
        load_runs([run])
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


@pytest.mark.parametrize("how", ["dotdot", "absolute"])
def test_augment_refuses_a_path_outside_the_run(run, how):
    _escape(run, how)
    _refused_by_augment(run, "line 2", "'file'")


def test_augment_refuses_two_lines_naming_one_file(run):
    lines = lines_of(run)
    lines[2]["file"], lines[2]["sha256"] = lines[1]["file"], lines[1]["sha256"]  # episode 2 -> episode 1's file
    write_lines(run, lines)
    _refused_by_augment(run, "line 3", "episode 2 must be in episodes/episode_000002.mcap")


def test_doctor_refuses_two_lines_naming_one_file(run):
    from pipeline.doctor import diagnose

    lines = lines_of(run)
    lines[2]["file"], lines[2]["sha256"] = lines[1]["file"], lines[1]["sha256"]
    write_lines(run, lines)
    assert not diagnose(run).ok


def test_augment_refuses_a_sha256_mismatch_before_reading(run, monkeypatch):
    import pipeline.augment.runs as runs

    path = run / "episodes" / "episode_000002.mcap"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    read = []
    monkeypatch.setattr(runs, "read_episode", lambda p: read.append(p))
    _refused_by_augment(run, "episode_000002.mcap", "sha256")
    assert read == []  # verified before any episode is read


@pytest.mark.parametrize("how", ["blank line", "line dropped"])
def test_augment_refuses_an_episode_file_its_manifest_does_not_list(run, how):
    from pipeline.doctor import diagnose

    lines = lines_of(run)
    text = [json.dumps(x) for x in lines]
    text[1] = "" if how == "blank line" else None
    (run / "manifest.jsonl").write_text("".join(t + "\n" for t in text if t is not None))
    _refused_by_augment(run, "episode_000001.mcap", "not in", "pipe collect")
    report = diagnose(run)  # doctor agrees: not ok, for the same file
    assert not report.ok and ("error", "unlisted", "episodes/episode_000001.mcap") in {
        (f.severity, f.code, f.file) for f in report.findings}


def test_augment_refuses_duplicate_episode_ids(run):
    lines = lines_of(run)
    write_lines(run, [*lines, lines[1]])
    _refused_by_augment(run, "episode 1 is listed twice")


def test_augment_refuses_a_copied_episode(run):
    lines = lines_of(run)
    shutil.copy(run / lines[0]["file"], run / lines[2]["file"])
    lines[2]["sha256"] = lines[0]["sha256"]
    write_lines(run, lines)
    _refused_by_augment(run, "same content")


@pytest.mark.parametrize("bad", [
    "[1, 2, 3]",
    '{"episode": "3"}',
    "cut-line",
    "big-id",
    "negative-id",
    "file-not-str",
    "skills-not-a-list",
    "unknown-skill",
    "salvaged-as-text",
])
def test_augment_refuses_bad_lines_with_one_line(run, bad):
    lines = lines_of(run)
    if bad == "cut-line":
        text = (run / MANIFEST).read_text()
        (run / MANIFEST).write_text(text[:-20])
        _refused_by_augment(run, "line 3", "not valid JSON")
        return
    if bad == "big-id":
        lines[1]["episode"] = 10**30
    elif bad == "negative-id":
        lines[1]["episode"] = -3
    elif bad == "file-not-str":
        lines[1]["file"] = 123
    elif bad == "skills-not-a-list":  # read by collect's summary
        lines[1]["skills"] = 5
    elif bad == "unknown-skill":
        lines[1]["skills"] = ["pick", "juggle"]
    elif bad == "salvaged-as-text":  # read by a resumed collect and by doctor
        lines[1]["salvaged"] = "no"
    else:
        lines[1] = bad
    write_lines(run, lines)
    _refused_by_augment(run, "line 2")


def test_augment_refuses_a_broken_run_json(run):
    (run / RUN_INFO).write_text('{"schema_version": 1, "task": 7}')
    _refused_by_augment(run, "run.json", "'task'")
    (run / RUN_INFO).write_text("{not json")
    _refused_by_augment(run, "run.json", "damaged")


def test_augment_refuses_a_symlinked_episode(run, tmp_path):
    outside = tmp_path / "outside.mcap"
    path = run / "episodes" / "episode_000001.mcap"
    shutil.move(path, outside)
    os.symlink(outside, path)
    _refused_by_augment(run, "symbolic link")


@pytest.mark.parametrize("key, value", [("n_transitions", 5), ("planner", "simulator-only"), ("seed", 7),
                                        ("goal_reached", True)])
def test_augment_refuses_a_manifest_line_its_file_disagrees_with(run, key, value):
    lines = lines_of(run)
    lines[1][key] = value
    write_lines(run, lines)
    _refused_by_augment(run, str(run / "episodes" / "episode_000001.mcap"), "disagrees with its line in",
                        f"({key}: manifest {value!r}, file")


def test_augment_refuses_an_episode_holding_fewer_transitions_than_its_metadata(run, monkeypatch):
    from dataclasses import replace

    from pipeline.augment import runs

    real = runs.read_episode
    monkeypatch.setattr(runs, "read_episode", lambda path: replace(real(path), transitions=real(path).transitions[:1]))
    _refused_by_augment(run, "episode_000000.mcap holds 1 transitions, its metadata and manifest line 2")


def test_augment_reads_a_good_run(run):
    eps = load_runs([run])
    assert [e.episode for e in eps] == [f"run/episode_{i:06d}" for i in range(3)]


# --------------------------------------------------------------------------- MDEs


def make_all_pairs(root: Path) -> Path:
    """Every (skill, model) pair rod-in-box plans with: make_mdes' simulator pairs, copied per model."""
    make_mdes(root)
    for skill in ("pick", "lift-and-drop"):
        src, dst = root / f"{skill}__simulator", root / f"{skill}__analytical-pick-place"
        shutil.copytree(src, dst)
        meta = json.loads((dst / "meta.json").read_text())
        (dst / "meta.json").write_text(json.dumps({**meta, "model": "analytical-pick-place"}))
    return root


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize("where", [("features", "mean"), ("target", "mean"), ("features", "std")])
def test_mde_refuses_non_finite_scaler_values(tmp_path, value, where):
    root = make_all_pairs(tmp_path / "MDES")
    path = root / "pick__simulator" / "meta.json"
    meta = json.loads(path.read_text())
    meta["scaler"][where[0]][where[1]][0] = value
    path.write_text(json.dumps(meta))  # writes NaN / Infinity, as a hand edit would
    with pytest.raises(MDELoadError, match="finite") as e:
        MDE.load(root / "pick__simulator")
    assert "\n" not in str(e.value)
    with pytest.raises(MDELoadError, match="finite"):
        MDESet.load(root, TASK)


def test_mde_set_refuses_a_missing_pair_of_the_task(tmp_path):
    root = make_all_pairs(tmp_path / "MDES")
    assert set(MDESet.load(root, TASK).mdes) == {(s, m) for s in ("pick", "lift-and-drop")
                                                 for m in ("simulator", "analytical-pick-place")}
    shutil.rmtree(root / "lift-and-drop__analytical-pick-place")
    with pytest.raises(MDELoadError, match="lift-and-drop__analytical-pick-place"):
        MDESet.load(root, TASK)
    (root / "pick__analytical-pick-place" / "meta.json").unlink()  # a dir without meta.json is no MDE either
    with pytest.raises(MDELoadError, match="pick__analytical-pick-place"):
        MDESet.load(root, TASK)
    partial = MDESet.load(root, TASK, complete=False)  # viewers show what there is
    assert ("pick", "simulator") in partial and ("pick", "analytical-pick-place") not in partial


def test_plan_cli_refuses_incomplete_mdes(tmp_path, monkeypatch, capsys):
    root = make_mdes(tmp_path / "MDES")  # simulator pairs only
    code, text = run_cli(monkeypatch, capsys, "plan", "--task", TASK, "--seed", "0", "--mdes", str(root))
    one_line_exit_2(code, text, "analytical-pick-place")


@pytest.mark.parametrize("how", ["manifest deleted", "manifest cut mid-line", "line dropped"])
def test_collect_resume_moves_unlisted_files_aside_and_never_overwrites_them(run, how):
    files = sorted((run / "episodes").glob("*.mcap"))
    before = {p.name: p.read_bytes() for p in files}
    if how == "manifest deleted":
        (run / MANIFEST).unlink()
    elif how == "manifest cut mid-line":
        (run / MANIFEST).write_bytes((run / MANIFEST).read_bytes()[:100])
    else:
        write_lines(run, lines_of(run)[:1] + lines_of(run)[2:])
    (run / "broken").mkdir()
    (run / "broken" / "episode_000001.mcap").write_bytes(b"moved aside by an earlier run")
    v = verify_run(run)  # what `pipe collect` does first when it resumes
    listed = {e["file"].split("/")[-1] for e in v.good}
    aside = {p.name: p.read_bytes() for p in (run / "broken").iterdir()}
    assert aside.pop("episode_000001.mcap") == b"moved aside by an earlier run"  # never overwritten either
    for name, data in before.items():  # every file is where the manifest lists it, or in broken/
        if name in listed:
            assert (run / "episodes" / name).read_bytes() == data
        else:
            assert data in aside.values() and not (run / "episodes" / name).exists()
    assert len(listed) + len(aside) == len(before) and len(v.broken) == len(aside)


def test_collect_with_missing_mdes_fails_before_the_run_is_made(tmp_path):
    from cli_helpers import assert_user_error, pipe

    (tmp_path / "empty").mkdir()
    res = pipe("collect", "--task", TASK, "--episodes", "1", "--out", tmp_path / "new", "--recipe", "small",
               "--mdes", tmp_path / "empty")
    assert_user_error(res, "no MDEs", "pipe train")
    assert not (tmp_path / "new").exists()  # so the same command without --mdes can start it


@pytest.mark.parametrize("command", ["inspect", "augment", "export-bag", "view", "collect"])
def test_every_reader_of_a_run_refuses_another_schema_version(run, command, monkeypatch, capsys, tmp_path):
    info = json.loads((run / RUN_INFO).read_text())
    (run / RUN_INFO).write_text(json.dumps({**info, "schema_version": SCHEMA_VERSION + 98}))
    args = {"inspect": [str(run)], "augment": [str(run), "--out", str(tmp_path / "data"), "--quiet"],
            "export-bag": [str(run), "--out", str(tmp_path / "bag")],
            "view": [str(run), "--save", str(tmp_path / "v.rrd")],
            "collect": ["--task", TASK, "--episodes", "1", "--out", str(run), "--recipe", "small"]}[command]
    code, text = run_cli(monkeypatch, capsys, command, *args)
    one_line_exit_2(code, text, "run.json", "schema version", str(SCHEMA_VERSION))
    assert not any((tmp_path / x).exists() for x in ("data", "bag", "v.rrd"))


@pytest.mark.parametrize("damage, words", [
    ("changed file", ["episode_000001.mcap", "sha256", "pipe doctor"]),
    ("bad line", ["manifest.jsonl line 2", "not valid JSON"]),
    ("lost line", ["episode_000001.mcap is on disk but not in", "manifest.jsonl", "pipe collect"]),
])
@pytest.mark.parametrize("command", ["view", "export-bag", "augment"])
def test_view_export_and_augment_refuse_a_damaged_run(run, command, damage, words, monkeypatch, capsys, tmp_path):
    if damage == "changed file":
        with open(run / "episodes" / "episode_000001.mcap", "ab") as f:
            f.write(b"\0")
    elif damage == "lost line":  # read as listed, the run would lose that episode unsaid
        write_lines(run, [line for line in lines_of(run) if line["episode"] != 1])
    else:
        text = (run / MANIFEST).read_text().splitlines()
        (run / MANIFEST).write_text("\n".join([text[0], "{not json", *text[2:]]) + "\n")
    out = tmp_path / {"view": "v.rrd", "export-bag": "bag", "augment": "data"}[command]
    code, text = run_cli(monkeypatch, capsys, command, str(run), "--save" if command == "view" else "--out", str(out))
    one_line_exit_2(code, text, *words)
    assert not out.exists()


def test_inspect_says_where_a_runs_manifest_and_files_disagree(run, monkeypatch, capsys):
    code, text = run_cli(monkeypatch, capsys, "inspect", str(run))
    assert code == 0 and "pipe doctor" not in text
    write_lines(run, lines_of(run)[:2] + ['{"episode": 2, "fi'])  # a line cut by a crash
    code, text = run_cli(monkeypatch, capsys, "inspect", str(run), "--json")
    assert code == 1
    report = json.loads(text.splitlines()[0])
    assert report["episodes"] == 3 and len(report["manifest_problems"]) == 2
    assert "line 3: not valid JSON" in report["manifest_problems"][0]
    assert report["manifest_problems"][1] == "1 episode file(s) not in manifest.jsonl"
    monkeypatch.setenv("COLUMNS", "60")  # a narrow terminal: each problem is still one line, for grep
    code, out, err = run_cli_streams(monkeypatch, capsys, "inspect", str(run))
    assert code == 1 and [line.startswith(str(run / "manifest.jsonl")) or line.startswith("1 episode file")
                          for line in err.splitlines()] == [True, True]
    assert all(line.endswith(f"`pipe doctor {run}` says more") for line in err.splitlines())


def test_doctor_points_from_the_output_of_rounds_to_its_first_four_runs(run, monkeypatch, capsys, tmp_path):
    # a reproduction's output and another stage's directory: tests/test_cli_errors.py, for every reader of runs
    repro = tmp_path / "rounds"
    for k in range(3):
        for task in ("rod-in-box", "rod-in-drawer"):
            shutil.copytree(run, repro / f"ROUND_{k}" / "runs" / task)
    code, text = run_cli(monkeypatch, capsys, "doctor", str(repro))
    listed = [repro / f"ROUND_{k}" / "runs" / t for k in (0, 1) for t in ("rod-in-box", "rod-in-drawer")]
    line = one_line_exit_2(code, text, "not a run directory", f"its runs: {', '.join(map(str, listed))}")
    assert "ROUND_2" not in line


# --------------------------------------------------------------------------- found by a bad-input audit


@pytest.mark.parametrize("out, words", [
    ("", ("current directory",)), (".", ("current directory",)), ("sub/..", ("current directory",)),
    ("x" * 300, ("255",)),
])
def test_out_that_is_no_directory_of_its_own_is_refused(tmp_path, monkeypatch, capsys, out, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    code, text = run_cli(monkeypatch, capsys, "train", str(tmp_path / "nothing"), "--out", out)
    one_line_exit_2(code, text, "--out", *words)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("target", ["nothing", "self"])
def test_out_that_is_a_dangling_or_looping_link_is_refused(tmp_path, monkeypatch, capsys, target):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nothing" if target == "nothing" else link)
    code, text = run_cli(monkeypatch, capsys, "train", str(tmp_path / "nothing"), "--out", str(link))
    one_line_exit_2(code, text, "--out", "symbolic link")


@pytest.mark.parametrize("args, words", [
    (["plan", "--task", "rod-in-box", "--seed", "0", "--timeout", "0"], ("--timeout", "greater than 0", "got 0.0")),
    (["plan", "--task", "rod-in-box", "--seed", "0", "--timeout", "nan"], ("--timeout", "greater than 0")),
    (["train", "DATA", "--out", "M", "--dmax-precision", "2"], ("--dmax-precision", "less than or equal to 1")),
    (["train", "DATA", "--out", "M", "--dmax", "guess"], ("--dmax", "unknown dmax mode", "data, paper, capped, tested")),
    (["augment", "RUN", "--out", "D", "--deviation", "euclid"], ("--deviation", "expected one of paper, contact")),
])
def test_an_option_its_config_refuses_is_one_line_naming_the_option(tmp_path, monkeypatch, capsys, args, words):
    monkeypatch.chdir(tmp_path)  # DATA, RUN, D: never made, the option is refused before any is read
    code, text = run_cli(monkeypatch, capsys, *args)
    one_line_exit_2(code, text, *words)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("body, words", [
    ('name = "../../escape"', ("name",)), ('name = "/tmp/abs"', ("name",)), ('name = ".hidden"', ("name",)),
    (f"[rounds]\nexplore_band = {10 ** 400}", ("explore_band",)),
    (f"seed = {'1' * 5001}", ("not valid TOML",)),
    ("x = " + "[" * 5000 + "]" * 5000, ("not valid TOML",)),
    ("[augment]\nn_noise = 1000000000000000000000000000000", ("n_noise",)),
    ("[eval]\nplanner = { params_per_skill = 1000000 }", ("eval.planner.params_per_skill", "1000")),
    ("[train]\nhidden = 5000", ("hidden", "4096")),
    ("[train]\nlayers = 40", ("layers", "32")),
])
def test_recipe_values_beyond_what_the_stages_can_use_are_one_line(tmp_path, monkeypatch, capsys, body, words):
    recipe = tmp_path / "r.toml"
    recipe.write_text(f'extends = "small"\n{body}\n')
    code, text = run_cli(monkeypatch, capsys, "reproduce", "--recipe", str(recipe), "--out", str(tmp_path / "o"))
    one_line_exit_2(code, text, *words)
    assert not (tmp_path / "o").exists()


def test_a_recipe_with_a_byte_order_mark_reads(tmp_path):
    from pipeline.recipe import load_recipe

    recipe = tmp_path / "bom.toml"
    recipe.write_bytes(b'\xef\xbb\xbfextends = "small"\n')
    assert load_recipe(str(recipe)).name == "bom"


def pick_table(n: int = 1):
    """A pick table of `n` rows that fits the schema."""
    import pandas as pd

    from pipeline.runs.table_schema import table_columns

    row = {c: 0.1 for c in table_columns("pick")}
    row.update(wrong=False, split="train", source_episode="e", transition=0, augmentation="none", task=TASK)
    return pd.DataFrame([row] * n).astype({"transition": "int64"})


def test_a_table_value_beyond_metres_and_radians_is_refused(tmp_path):
    # 1e300 passed as finite, overflowed training to inf and left a meta.json no reader accepts
    from pipeline.runs.table_schema import table_problem

    df = pick_table()
    assert table_problem(df, "pick") is None
    df.loc[0, "param_x"] = -1e3  # the bound itself fits
    df.loc[0, "deviation"] = 1e3
    assert table_problem(df, "pick") is None
    df.loc[0, "deviation"] = np.nextafter(1e3, np.inf)
    assert "'deviation'" in table_problem(df, "pick") and "at most 1000" in table_problem(df, "pick")
    df.loc[0, "deviation"] = 0.1
    df.loc[0, "param_x"] = 1e300
    assert "at most 1000" in table_problem(df, "pick")


def test_a_table_holds_its_columns_in_order_and_no_others():
    from pipeline.runs.table_schema import table_problem

    df = pick_table()
    assert "column 'extra' not in DataFrameSchema" in table_problem(df.assign(extra=1.0), "pick")
    assert "column 'task' out-of-order" in table_problem(df[list(df.columns[-1:]) + list(df.columns[:-1])], "pick")
    assert "'transition'" in table_problem(df.astype({"transition": "float64"}), "pick")  # not coerced
    assert len(table_problem(df.assign(**{"x" * 400: 1.0}), "pick")) == 300  # one line, of bounded length


def test_a_table_problem_is_the_first_one_alone():
    from pipeline.runs.table_schema import table_problem

    df = pick_table(3).assign(param_x=1e4, deviation=-1.0)
    assert table_problem(df, "pick") == ("Column 'param_x' failed series or dataframe validator 0: "
                                         "<Check <lambda>: finite, at most 1000 in size>")


# --------------------------------------------------------------------------- doctor on a run, one fault each


def _no_manifest(run: Path) -> None:
    (run / MANIFEST).unlink()


def _lines_changed(**change):
    def apply(run: Path) -> None:
        lines = lines_of(run)
        lines[1].update(change)
        write_lines(run, lines)
    return apply


EP = [f"episodes/episode_{i:06d}.mcap" for i in range(3)]
DOCTOR_FAULTS = {  # fault -> the findings (severity, code, file) and the words of the first
    "as made": (lambda run: None, [], ""),
    "no manifest": (_no_manifest, [("warning", "no-manifest", MANIFEST)] + [("error", "unlisted", f) for f in EP],
                    "no episode has finished yet"),
    "a transition count off": (_lines_changed(n_transitions=5), [("error", "manifest-mismatch", EP[1])],
                               "n_transitions: manifest 5, file 2"),
    "a salvaged file's count": (_lines_changed(n_transitions=1, salvaged=True), [], ""),  # a salvage keeps a prefix
    "a salvaged file's seed off": (_lines_changed(n_transitions=1, salvaged=True, seed=7),
                                   [("error", "manifest-mismatch", EP[1])], "seed: manifest 7, file 1"),
}


@pytest.mark.parametrize("fault", list(DOCTOR_FAULTS))
def test_doctor_reports_each_fault_of_a_run(run, fault):
    from pipeline.doctor import diagnose

    change, want, words = DOCTOR_FAULTS[fault]
    change(run)
    report = diagnose(run)
    assert [(f.severity, f.code, f.file) for f in report.findings] == want
    assert words in (report.findings[0].message if want else "")
    assert (len(report.errors), len(report.warnings), report.ok) == (
        sum(s == "error" for s, _, _ in want), sum(s == "warning" for s, _, _ in want), not any(
            s == "error" for s, _, _ in want))
    assert report.files_checked == (0 if fault == "no manifest" else 3)


def test_doctor_checks_the_sha256_of_a_file_with_warnings(run, monkeypatch):
    import pipeline.doctor as doctor
    from pipeline.runs.checker import Issue

    real = doctor.check_episode
    monkeypatch.setattr(doctor, "check_episode", lambda path: [*real(path), Issue("warning", "tf-rate", "slow /tf")])
    lines = lines_of(run)
    lines[2]["sha256"] = "0" * 64
    write_lines(run, lines)
    found = [(f.severity, f.code, f.file) for f in doctor.diagnose(run).findings]
    assert found == [("warning", "tf-rate", f) for f in EP] + [("error", "sha256", EP[2])]


def _truncate(path: Path, keep: float | int) -> bytes:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep) if isinstance(keep, float) else keep])
    return path.read_bytes()


def test_doctor_repair_salvages_a_cut_file_beside_what_broken_already_holds(run):
    from pipeline.doctor import diagnose, repair

    (run / "broken").mkdir()
    (run / "broken" / "earlier.mcap").write_bytes(b"kept")
    cut = _truncate(run / EP[1], 0.6)
    assert [f.code for f in diagnose(run).errors] == ["truncated"]
    report = repair(run)
    assert [r.file for r in report.repairs] == [EP[1]] and not report.repair_failures and report.ok
    assert sorted(p.name for p in (run / "broken").iterdir()) == ["earlier.mcap", "episode_000001.mcap.orig"]
    assert (run / "broken" / "earlier.mcap").read_bytes() == b"kept"
    assert (run / "broken" / "episode_000001.mcap.orig").read_bytes() == cut
    line = lines_of(run)[1]
    assert line["salvaged"] is True and line["salvaged_from"] == "broken/episode_000001.mcap.orig"
    assert [x["episode"] for x in lines_of(run)] == [0, 1, 2]


def test_doctor_repair_that_finds_nothing_to_salvage_leaves_the_run_as_it_was(run):
    from pipeline.doctor import repair

    cut = _truncate(run / EP[1], 200)  # the header and a little more: no whole message
    manifest = (run / MANIFEST).read_bytes()
    report = repair(run)
    assert [(f.code, f.file) for f in report.repair_failures] == [("repair-failed", EP[1])] and not report.repairs
    assert report.repair_failures[0].message == (  # the salvage's scratch file is not named
        "nothing usable to salvage (no `episode` metadata record; not an episode file of this pipeline); rerun "
        "`pipe collect` with the same settings to re-collect it")
    assert (run / EP[1]).read_bytes() == cut and (run / MANIFEST).read_bytes() == manifest
    assert not (run / "broken").exists()  # the folder it made for the salvage is gone again


def test_doctor_repair_on_a_full_disk_says_so_and_leaves_the_run_as_it_was(run, monkeypatch):
    import errno

    from pipeline import doctor

    cut = _truncate(run / EP[1], 0.6)
    manifest = (run / MANIFEST).read_bytes()

    def full(path, out):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out))

    monkeypatch.setattr(doctor, "salvage_episode", full)
    report = doctor.repair(run)
    assert [(f.code, f.file) for f in report.repair_failures] == [("repair-failed", EP[1])] and not report.repairs
    assert report.repair_failures[0].message == (
        f"the disk refused it (No space left on device: {run / 'broken' / 'episode_000001.mcap.salvaged'}); free the "
        "disk or fix the folder, and repair again")
    assert (run / EP[1]).read_bytes() == cut and (run / MANIFEST).read_bytes() == manifest
    assert not (run / "broken").exists()


def test_doctor_repair_of_a_run_it_cannot_write_is_refused_and_doctor_still_reads_it(run, monkeypatch):
    from pipeline import doctor
    from planner.errors import UserError

    _truncate(run / EP[1], 0.6)
    monkeypatch.setattr(os, "access", lambda path, mode: Path(path) != run)  # a read-only share
    with pytest.raises(UserError) as e:
        doctor.repair(run)
    assert str(e.value) == (f"{run} is not writable: --repair moves each damaged file to its broken/ and rewrites "
                            "its manifest; copy the run to a writable folder and repair the copy, or run without "
                            "--repair")
    assert [f.code for f in doctor.diagnose(run).errors] == ["truncated"]


@pytest.mark.parametrize("command", ["inspect", "import-bag"])
def test_a_fifo_or_a_device_is_refused_before_it_is_read(tmp_path, command):
    from cli_helpers import assert_user_error, pipe

    fifo = tmp_path / "episode.mcap"
    os.mkfifo(fifo)
    mapping = tmp_path / "map.toml"
    mapping.write_text('task = "rod-in-box"\n[topics]\nee = "/a"\nrod0 = "/b"\nrod1 = "/c"\ngripper = "/w"\n'
                       '[skills]\ntopic = "/s"\n')
    extra = ["--mapping", mapping, "--out", tmp_path / "run"] if command == "import-bag" else []
    # reading one would block (a FIFO) or never end (/dev/zero): the timeout fails the test instead
    assert_user_error(pipe(command, fifo, *extra, timeout=60), str(fifo), "is a FIFO (named pipe)")
    zero = Path("/dev/zero")
    assert_user_error(pipe(command, zero, *extra, timeout=60), str(zero),
                      "is a character device" if command == "import-bag" else "is neither a run directory nor")
    assert not (tmp_path / "run").exists()


def test_an_episode_file_shorter_than_any_mcap_file_is_called_truncated(tmp_path, monkeypatch, capsys):
    from pipeline.runs.reader import MIN_MCAP_BYTES

    cut = tmp_path / "episode_000000.mcap"
    cut.write_bytes(b"\x89MCAP0\r\n" + b"\x01" * (MIN_MCAP_BYTES - 9))
    code, text = run_cli(monkeypatch, capsys, "inspect", str(cut))
    one_line_exit_2(code, text, str(cut), f"{MIN_MCAP_BYTES - 1} bytes, shorter than any MCAP file: truncated")
