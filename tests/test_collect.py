"""`pipe collect` end to end on tiny runs: ROS 2 tool compatibility, crash-resume, determinism
across worker counts and executors, and `pipe inspect` / `pipe doctor` on damaged files."""

from __future__ import annotations

import dataclasses
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import write_recipe
from run_helpers import fingerprints, manifest_content

from pipeline.runs import format as episode_format
from pipeline.runs.reader import read_episode, read_frames
from pipeline.runs.writer import write_episode
from planner.digest import sha256_file
from pipeline.runs.manifest import EPISODES, MANIFEST, read_manifest
from pipeline.runs.run_dir import BROKEN
from planner.constants import SCHEMA_VERSION

PIPE = str(Path(sys.executable).with_name("pipe"))
TASK = "rod-in-box"
N_EPISODES = 3
# The expansion limit, not the clock, ends every search: a time limit would make the episodes depend
# on how busy the machine is, and these tests compare episodes bit for bit.
RECIPE = """\
name = "tiny"
[collect]
methods = ["analytical-only", "random-model"]
planner = { timeout_s = 3600.0, max_expansions = 10, params_per_skill = 3 }
"""


def pipe(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([PIPE, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def collect_args(run: Path, recipe: Path, *extra: str) -> list[str]:
    return ["collect", "--task", TASK, "--episodes", str(N_EPISODES), "--out", str(run), "--recipe", str(recipe),
            "--quiet", *extra]


def collect(run: Path, recipe: Path, *extra: str) -> None:
    # a hang guard, not a speed bound: a local Ray starting beside a parallel test run takes minutes
    r = pipe(*collect_args(run, recipe, *extra), timeout=600)
    assert r.returncode == 0, r.stderr


def assert_same_episodes(run: Path, reference: Path) -> None:
    have, want = fingerprints(run), fingerprints(reference)
    assert len(want) == N_EPISODES
    # the comparison means something only if the reference executed skills: transitions in the files
    # and in the manifest, in more than one episode
    ref_transitions = [len(read_episode(p).transitions) for p in sorted((reference / EPISODES).glob("*.mcap"))]
    assert sum(t > 0 for t in ref_transitions) >= 2, ref_transitions
    assert [e["n_transitions"] for e in manifest_content(reference)] == ref_transitions
    assert have == want
    assert manifest_content(run) == manifest_content(reference)


def assert_clean_failure(r: subprocess.CompletedProcess, rc: int) -> None:
    assert r.returncode == rc, (r.stdout, r.stderr)
    assert "Traceback" not in r.stdout + r.stderr


@pytest.fixture(scope="module")
def recipe(tmp_path_factory) -> Path:
    return write_recipe(tmp_path_factory, RECIPE)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory, recipe: Path) -> Path:
    """An uninterrupted serial run: every other run must match it."""
    run = tmp_path_factory.mktemp("reference") / "run"
    collect(run, recipe)
    return run


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# --------------------------------------------------------------------------- readable by ROS 2 tools

_READER_SCRIPT = """
import json, sys
from pathlib import Path
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

out = {}
for p in sys.argv[1:]:
    ros, mc, skills = {}, {}, []
    with AnyReader([Path(p)]) as reader:  # only the message definitions embedded in the file
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            ros[conn.topic] = ros.get(conn.topic, 0) + 1
            if conn.topic == "/mde/transition":
                skills.append([msg.skill, sorted(m.model for m in msg.predictions)])
    with open(p, "rb") as f:
        for _s, channel, _m, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert decoded is not None
            mc[channel.topic] = mc.get(channel.topic, 0) + 1
    out[Path(p).name] = {"rosbags": ros, "mcap": mc, "skills": skills}
assert not [m for m in sys.modules if m.split(".")[0] in ("pipeline", "planner")]
print(json.dumps(out))
"""


def test_episode_files_read_by_rosbags_and_mcap_without_project_code(reference_run: Path) -> None:
    files = sorted((reference_run / EPISODES).glob("*.mcap"))
    r = subprocess.run([sys.executable, "-c", _READER_SCRIPT, *map(str, files)], capture_output=True, text=True,
                       timeout=120, cwd=reference_run)
    assert r.returncode == 0, r.stderr
    seen = json.loads(r.stdout)
    assert set(seen) == {f.name for f in files}
    for f in files:
        ep = read_episode(f)
        counts = seen[f.name]
        assert counts["rosbags"] == counts["mcap"]
        assert counts["rosbags"]["/tf"] == ep.n_frames == counts["rosbags"]["/joint_states"]
        assert counts["rosbags"]["/mde/plan"] == 1
        assert counts["rosbags"].get("/mde/transition", 0) == len(ep.transitions)
        assert counts["skills"] == [[t.skill, sorted(p.model for p in t.predictions)] for t in ep.transitions]


# --------------------------------------------------------------------------- determinism and resume


def test_workers_1_and_2_give_identical_episodes(tmp_path: Path, recipe: Path, reference_run: Path) -> None:
    run = tmp_path / "run"
    collect(run, recipe, "--workers", "2")
    assert_same_episodes(run, reference_run)


def _manifest_lines(run: Path) -> int:
    try:
        return sum(1 for line in (run / MANIFEST).read_text().splitlines() if line.strip())
    except FileNotFoundError:
        return 0


def test_sigkill_mid_run_then_rerun_matches_uninterrupted(tmp_path: Path, recipe: Path, reference_run: Path) -> None:
    run = tmp_path / "run"
    proc = subprocess.Popen([PIPE, *collect_args(run, recipe)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while _manifest_lines(run) < 1:
            assert proc.poll() is None, "collect ended before it could be killed"
            assert time.monotonic() < deadline, "no episode finished in time"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert 1 <= _manifest_lines(run) < N_EPISODES, "the kill did not land mid-run"
    collect(run, recipe)
    assert_same_episodes(run, reference_run)
    assert not list((run / EPISODES).glob("*.tmp"))
    r = pipe("doctor", run)
    assert r.returncode == 0, r.stdout


def _drop_line(run: Path, episode: int) -> dict:
    """Episode `episode`'s manifest line removed, as a stop between its file's rename and its line would."""
    lines = (run / MANIFEST).read_text().splitlines()
    dropped = next(json.loads(x) for x in lines if json.loads(x)["episode"] == episode)
    (run / MANIFEST).write_text("".join(x + "\n" for x in lines if json.loads(x)["episode"] != episode))
    return dropped


def test_a_resume_adopts_an_episode_file_whose_manifest_line_was_lost(tmp_path: Path, recipe: Path,
                                                                      reference_run: Path) -> None:
    run = copy_run(reference_run, tmp_path / "run")
    dropped = _drop_line(run, 1)
    inode = (run / dropped["file"]).stat().st_ino
    r = pipe(*collect_args(run, recipe))
    assert r.returncode == 0, r.stderr
    assert "unlisted files adopted" in r.stdout and (run / dropped["file"]).stat().st_ino == inode  # not written again
    adopted = next(e for e in read_manifest(run)[0] if e["episode"] == 1)
    assert adopted == {k: v for k, v in dropped.items() if k != "wall_time_s"}  # as collection listed it
    assert not (run / "broken").exists()
    assert_same_episodes(run, reference_run)


def _plan_without_stats(path: Path) -> None:
    ep, frames = read_episode(path), read_frames(path)
    plan = dataclasses.replace(ep.plan, stats={})  # an episode written by other code
    write_episode(path, metadata=ep.metadata, frames=frames, transitions=ep.transitions, plan=plan)


@pytest.mark.parametrize("how", ["another episode's file", "no search statistics"])
def test_a_resume_moves_aside_an_unlisted_file_it_cannot_adopt_and_collects_the_episode(
        tmp_path: Path, recipe: Path, reference_run: Path, how: str) -> None:
    run = copy_run(reference_run, tmp_path / "run")
    dropped = _drop_line(run, 1)
    if how == "another episode's file":
        shutil.copy(run / EPISODES / "episode_000000.mcap", run / dropped["file"])  # whole, but episode 0's
    else:
        _plan_without_stats(run / dropped["file"])
    collect(run, recipe)
    assert [p.name for p in (run / "broken").iterdir()] == ["episode_000001.mcap"]
    assert "wall_time_s" in next(e for e in read_manifest(run)[0] if e["episode"] == 1)  # collected again
    assert_same_episodes(run, reference_run)


def test_simulator_workers_give_the_same_episodes_as_in_process(tmp_path: Path, recipe: Path,
                                                                 reference_run: Path) -> None:
    # random-model plans with the simulator, and every transition is labelled by it: through the pool
    run = tmp_path / "run"
    collect(run, recipe, "--sim-workers", "2")
    assert_same_episodes(run, reference_run)


def test_ray_executor_gives_same_episodes_as_local(tmp_path: Path, recipe: Path, reference_run: Path) -> None:
    # Ray is in the test extra: without it this test fails rather than skips
    import ray  # noqa: F401
    run = tmp_path / "run"
    collect(run, recipe, "--executor", "ray")
    assert_same_episodes(run, reference_run)


def test_ray_executor_with_simulator_actors_gives_same_episodes_as_local(tmp_path: Path, recipe: Path,
                                                                        reference_run: Path) -> None:
    # each job's simulator predictions on 2 Ray actors (planner.models.sim_actors)
    import ray  # noqa: F401
    run = tmp_path / "run"
    collect(run, recipe, "--executor", "ray", "--sim-workers", "2")
    assert_same_episodes(run, reference_run)


# --------------------------------------------------------------------------- inspect and doctor


def test_inspect_run_and_file_agree_with_manifest(reference_run: Path) -> None:
    r = pipe("inspect", reference_run, "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    entries, _ = read_manifest(reference_run)
    assert report["episodes"] == N_EPISODES and report["unreadable"] == []
    assert report["transitions"] == sum(e["n_transitions"] for e in entries)
    assert report["goal_reached"] == sum(e["goal_reached"] for e in entries)
    skills = {s for e in entries for s in e["skills"]}
    assert set(report["transitions_per_skill"]) == skills
    for row in report["deviations"]:
        assert 0 <= row["mean_deviation"] <= row["max_deviation"]
    one = pipe("inspect", reference_run / entries[0]["file"])
    assert one.returncode == 0, one.stderr
    assert "deviation" in one.stdout
    doc = pipe("doctor", reference_run, "--json")
    assert doc.returncode == 0, doc.stdout
    assert json.loads(doc.stdout)["files_checked"] == N_EPISODES


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _zero(path: Path) -> None:
    path.write_bytes(b"")


def _garbage(path: Path) -> None:
    path.write_bytes(random.Random(0).randbytes(4096))


def _other_schema(path: Path) -> None:
    ep, frames = read_episode(path), read_frames(path)
    old = episode_format.SCHEMA_VERSION
    episode_format.SCHEMA_VERSION = old + 1  # as a newer pipeline would write it
    try:
        write_episode(path, metadata=ep.metadata, frames=frames, transitions=ep.transitions, plan=ep.plan)
    finally:
        episode_format.SCHEMA_VERSION = old


DAMAGE = {  # how, the doctor's error code, words the one-line error must contain
    "truncated": (_truncate, "truncated", "truncated"),
    "zero-byte": (_zero, "empty", "empty"),
    "garbage": (_garbage, "not-mcap", "not an MCAP file"),
    "schema-version": (_other_schema, "schema-version", "schema version"),
}


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_inspect_and_doctor_report_damaged_files(tmp_path: Path, reference_run: Path, kind: str) -> None:
    damage, code, words = DAMAGE[kind]
    run = copy_run(reference_run, tmp_path / "run")
    rel = f"{EPISODES}/episode_000001.mcap"
    damage(run / rel)
    damaged = (run / rel).read_bytes()

    one = pipe("inspect", run / rel)  # a single bad file: bad input
    assert_clean_failure(one, 2)
    lines = one.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], one.stderr

    whole = pipe("inspect", run, "--json")  # a run: the other episodes, and an error row
    assert_clean_failure(whole, 1)
    report = json.loads(whole.stdout)
    assert report["episodes"] == N_EPISODES - 1
    assert [u["file"] for u in report["unreadable"]] == [rel]
    assert words in report["unreadable"][0]["error"]

    doc = pipe("doctor", run, "--json")
    assert_clean_failure(doc, 1)
    errors = [f for f in json.loads(doc.stdout)["findings"] if f["severity"] == "error"]
    assert {f["file"] for f in errors} == {rel}
    assert code in {f["code"] for f in errors}
    table = pipe("doctor", run)
    assert_clean_failure(table, 1)
    assert code in table.stdout

    fixed = pipe("doctor", run, "--repair", "--json")
    if kind != "truncated":  # nothing a salvage can do: left exactly as it was
        assert_clean_failure(fixed, 1)
        assert (run / rel).read_bytes() == damaged
        assert not (run / BROKEN).exists()
        return
    assert fixed.returncode == 0, fixed.stdout
    assert [r["file"] for r in json.loads(fixed.stdout)["repairs"]] == [rel]
    assert (run / BROKEN / "episode_000001.mcap.orig").read_bytes() == damaged
    entry = next(e for e in read_manifest(run)[0] if e["file"] == rel)
    assert entry["salvaged"] is True and entry["sha256"] == sha256_file(run / rel)
    assert entry["n_transitions"] == len(read_episode(run / rel).transitions)
    again = pipe("doctor", run)
    assert again.returncode == 0, again.stdout
    assert pipe("inspect", run).returncode == 0


@pytest.mark.parametrize("change, code, words", [
    ({"schema_version": 0}, "schema-version", "reads schema version"),
    ({"schema_version": None}, "schema-version", "schema_version"),
    ({"schema_version": "1"}, "schema-version", "schema_version"),
    ({"task": "rod-in-cup"}, "run-info", "unknown task"),
    ({"seed": -1}, "run-info", "'seed'"),
])
def test_doctor_names_what_is_wrong_with_run_json(tmp_path: Path, reference_run: Path, change, code, words) -> None:
    from pipeline.doctor import diagnose

    run = copy_run(reference_run, tmp_path / "run")
    info = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({k: v for k, v in {**info, **change}.items() if v is not None}))
    found = [f for f in diagnose(run).findings if f.file == "run.json"]
    assert [f.code for f in found] == [code], found
    assert words in found[0].message and "\n" not in found[0].message


def test_doctor_run_level_findings(tmp_path: Path, reference_run: Path) -> None:
    from pipeline.doctor import diagnose

    run = copy_run(reference_run, tmp_path / "run")
    info = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**info, "schema_version": SCHEMA_VERSION + 1}))
    entries, _ = read_manifest(run)
    (run / entries[0]["file"]).unlink()
    shutil.copy(run / entries[1]["file"], run / EPISODES / "episode_000099.mcap")
    lines = (run / MANIFEST).read_text().splitlines()
    line2 = json.loads(lines[2])
    lines[2] = json.dumps({**line2, "sha256": "0" * 64, "goal_reached": not line2["goal_reached"]})
    (run / MANIFEST).write_text("\n".join(lines) + "\n{cut")
    report = diagnose(run)
    found = {(f.severity, f.code, f.file) for f in report.findings}
    assert found == {
        ("error", "schema-version", "run.json"),
        ("error", "missing", entries[0]["file"]),
        ("error", "sha256", entries[2]["file"]),
        ("error", "manifest-mismatch", entries[2]["file"]),  # goal_reached disagrees with the file
        ("error", "unlisted", f"{EPISODES}/episode_000099.mcap"),  # augment refuses both
        ("error", "manifest-lines", MANIFEST),
    }
    assert not report.ok and report.files_checked == N_EPISODES


def test_ray_address_follows_rays_conventions(monkeypatch) -> None:
    from pipeline.executors import ensure_ray, ray_address
    from planner.errors import UserError

    import ray  # the test extra installs it: a missing Ray must fail here, loudly

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert ray_address(None) is None and ray_address("auto") == "auto"
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    assert ray_address(None) == "127.0.0.1:1" and ray_address("10.0.0.2:6379") == "10.0.0.2:6379"
    with pytest.raises(UserError, match="127.0.0.1:1"):  # RAY_ADDRESS is used, and checked, when no option is given
        ensure_ray(None)
    # "auto" and no cluster: Ray raises ConnectionError. Ray finds a cluster by its running processes
    # too, so the test cannot rely on there being none (another test module may run a local Ray now)
    monkeypatch.setenv("RAY_ADDRESS", "auto")

    def no_cluster(address=None, **_):
        assert address == "auto"
        raise ConnectionError("Could not find any running Ray instance. Please specify the one to connect to.")

    monkeypatch.setattr(ray, "init", no_cluster)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    with pytest.raises(UserError, match="ray start --head"):
        ensure_ray(None)


def test_every_job_gets_fresh_models() -> None:
    """A pool kept per worker let one episode's simulator rollouts shift the next episode's plan
    (RodInDrawer, 1 against 2 workers): each job builds and closes its own models."""
    from pipeline.collect.episode import model_pool

    with model_pool("rod-in-box") as a, model_pool("rod-in-box") as b:
        assert a is not b and a.get("simulator") is not b.get("simulator")
    assert not a._models  # closed at the end of the job
