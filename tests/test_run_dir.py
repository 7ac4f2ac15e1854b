"""A run directory's identity and housekeeping by hand: a new run is recognised and given its run.json,
an existing one is resumed only with its own settings, and what is moved aside or cleaned is counted."""

from __future__ import annotations

import json

import pytest

from pipeline.runs.manifest import MANIFEST, RunError
from pipeline.runs.run_dir import BROKEN, RUN_INFO, RunDir, free_name, move_aside, verify_run
from planner.constants import SCHEMA_VERSION

IDENTITY = {"task": "rod-in-box", "seed": 2, "methods": ["ours"]}


def test_a_run_is_new_until_it_has_a_run_json_and_an_existing_one_resumes_only_with_its_settings(tmp_path):
    run = RunDir(tmp_path / "run")
    assert run.check(IDENTITY) is True  # not there yet
    (tmp_path / "run").mkdir()
    assert run.check(IDENTITY) is True  # made beforehand, empty: still new
    run.open(IDENTITY, new=True)
    assert json.loads((tmp_path / "run" / RUN_INFO).read_text()) == {"schema_version": SCHEMA_VERSION, **IDENTITY}
    assert run.check(IDENTITY) is False  # resumed
    with pytest.raises(RunError) as e:
        run.check({**IDENTITY, "seed": 3})
    assert str(e.value) == (f"{tmp_path / 'run'} was made with seed=2, not 3; rerun with the same settings to "
                            "resume, or choose another --out")
    with pytest.raises(RunError, match="was made with task='rod-in-box', not 'rod-in-drawer'"):  # the first key named
        run.check({**IDENTITY, "task": "rod-in-drawer", "seed": 3})
    with pytest.raises(RunError, match="was made with planner=None, not"):  # a key the run.json lacks
        run.check({**IDENTITY, "planner": {"timeout_s": 1}})


def test_a_folder_with_a_manifest_but_no_run_json_or_that_is_a_file_is_no_run(tmp_path):
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / MANIFEST).write_text("")
    with pytest.raises(RunError, match=f"has a manifest but no {RUN_INFO}: not a run of this tool"):
        RunDir(tmp_path / "other").check(IDENTITY)
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunError, match="is a file, not a run directory"):
        RunDir(tmp_path / "file").check(IDENTITY)


def test_what_is_moved_aside_never_overwrites_what_was_moved_before(tmp_path):
    assert free_name(tmp_path / "a.mcap") == tmp_path / "a.mcap"
    for name in ("a.mcap", "a.mcap.1"):
        (tmp_path / name).write_text(name)
    assert free_name(tmp_path / "a.mcap") == tmp_path / "a.mcap.2"
    run = tmp_path / "run"
    (run / "episodes").mkdir(parents=True)
    moved = []
    for text in ("first", "second"):
        (run / "episodes" / "e.mcap").write_text(text)
        moved.append(move_aside(run, run / "episodes" / "e.mcap"))
    assert moved == [run / BROKEN / "e.mcap", run / BROKEN / "e.mcap.1"]
    assert [p.read_text() for p in moved] == ["first", "second"]


def test_verifying_a_run_removes_unfinished_temporaries_and_counts_them(tmp_path):
    run = RunDir(tmp_path / "run")
    clean = run.open(IDENTITY, new=True)
    assert (clean.good, clean.broken, clean.adopted, clean.unparsable_lines, clean.removed_tmp) == ([], [], [], 0, 0)
    for name in ("episode_000000.mcap.tmp", "episode_000001.mcap.tmp"):
        (tmp_path / "run" / "episodes" / name).write_bytes(b"half")
    v = verify_run(tmp_path / "run")
    assert v.removed_tmp == 2 and list((tmp_path / "run" / "episodes").iterdir()) == []
    (tmp_path / "run" / MANIFEST).write_text('{"episode": 0, "fi')  # a line cut by a crash
    assert verify_run(tmp_path / "run").unparsable_lines == 1
    assert (tmp_path / "run" / MANIFEST).read_text() == ""  # rewritten with the good lines: none


def _run_with_episodes(root, n: int):
    """A run of `n` small episode files, each listed in the manifest (tests/test_door.py's), and its lines."""
    from test_door import make_run

    make_run(root, n)
    return RunDir(root), [json.loads(line) for line in (root / MANIFEST).read_text().splitlines()]


def test_verifying_a_run_keeps_good_episodes_and_moves_every_other_file_aside(tmp_path):
    root = tmp_path / "run"
    run, entries = _run_with_episodes(root, 6)
    (root / MANIFEST).write_text((root / MANIFEST).read_text() + json.dumps({**entries[0], "goal_reached": True}) + "\n")
    (root / entries[1]["file"]).unlink()  # missing
    (root / entries[2]["file"]).write_bytes((root / entries[2]["file"]).read_bytes() + b"x")  # changed
    (root / MANIFEST).write_text((root / MANIFEST).read_text().replace(
        json.dumps(entries[3]), json.dumps({**entries[3], "salvaged": True})))
    (root / entries[4]["file"]).unlink()
    (root / entries[4]["file"]).symlink_to(root / entries[5]["file"])  # a link, even to a good file
    extra = root / "episodes" / "episode_000009.mcap"
    extra.write_bytes((root / entries[5]["file"]).read_bytes())  # on disk, listed nowhere
    v = verify_run(root)
    assert [e["episode"] for e in v.good] == [0, 5] and v.good[0] == entries[0]  # the first line of episode 0 counts
    assert v.broken == [
        "episode 1: file missing", "episode 2: sha256 differs from the manifest",
        "episode 3: salvaged prefix of a damaged file; collected again in full",
        "episode 4: a symbolic link, not a file of the run (the link is moved aside, never followed)",
        "episodes/episode_000009.mcap: not in the manifest; moved to broken/episode_000009.mcap"]
    assert sorted(p.name for p in (root / BROKEN).iterdir()) == [
        "episode_000002.mcap", "episode_000003.mcap", "episode_000004.mcap", "episode_000009.mcap"]
    assert (root / BROKEN / "episode_000004.mcap").is_symlink()  # moved as a link, its target untouched
    assert (root / entries[5]["file"]).is_file()
    assert [json.loads(line) for line in (root / MANIFEST).read_text().splitlines()] == [entries[0], entries[5]]


def test_an_unlisted_file_the_run_would_collect_under_its_name_is_adopted(tmp_path):
    root = tmp_path / "run"
    run, entries = _run_with_episodes(root, 2)
    (root / MANIFEST).write_text(json.dumps(entries[0]) + "\n")  # episode 1's line lost
    offered = []

    def adopt(path):
        offered.append(path)
        return entries[1] if path.name == "episode_000001.mcap" else None

    v = verify_run(root, adopt)
    assert offered == [root / entries[1]["file"]]
    assert (v.good, v.adopted, v.broken) == (entries, [entries[1]["file"]], [])
    assert [json.loads(line) for line in (root / MANIFEST).read_text().splitlines()] == entries
    (root / MANIFEST).write_text(json.dumps(entries[0]) + "\n")
    v = verify_run(root, lambda path: {**entries[1], "file": "episodes/episode_000007.mcap"})  # another name's entry
    assert v.adopted == [] and v.broken == ["episodes/episode_000001.mcap: not in the manifest; moved to "
                                            "broken/episode_000001.mcap"]
    assert [json.loads(line) for line in (root / MANIFEST).read_text().splitlines()] == [entries[0]]


def test_a_resumed_run_is_checked_before_it_is_touched_and_its_manifest_rewritten_only_when_needed(tmp_path):
    root = tmp_path / "run"
    run, entries = _run_with_episodes(root, 2)
    made = {"task": "rod-in-box", "seed": 0}  # what make_run's run.json records
    inode = (root / MANIFEST).stat().st_ino
    assert run.check(made) is False and run.open(made, new=False).good == entries  # opened again
    assert (root / MANIFEST).stat().st_ino == inode  # a clean run's manifest is left as it is
    (root / MANIFEST).write_text((root / MANIFEST).read_text() + json.dumps(entries[1]) + "\n")  # a line twice
    assert verify_run(root).broken == []
    assert [json.loads(line) for line in (root / MANIFEST).read_text().splitlines()] == entries
    (root / MANIFEST).write_text((root / MANIFEST).read_text() + json.dumps({**entries[1], "file": "../x.mcap"}) + "\n")
    with pytest.raises(RunError, match="line 3"):  # a line that could lead out of the run: refused at the check
        run.check(made)
