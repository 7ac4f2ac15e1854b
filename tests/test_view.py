"""`pipe view`: rerun recordings of runs, episodes and evaluations, read back with rerun.chunk.RrdReader."""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli
from mde_helpers import write_hand_mde
from rerun.chunk import RrdReader

from pipeline.runs.writer import write_episode
from planner.constants import BOX_CENTER, DMAX, ROD_WIDTH, TASK_MODELS
from planner.records import Frame, ModelPrediction, PlanRecord, PlanStep, Transition
from pipeline.runs.reader import read_episode
from pipeline.view.geometry import ANCHOR_COLOR, MODEL_COLORS, box_parts_world, drawer_parts_local
from planner.state import DRAWER, EE, ROD0, ROD1, STATE_DIM, State
from planner.world.scene import JOINT_NAMES, LINK_FRAMES, drawer_front_closed

N_FRAMES = 40
DT = 0.04  # 25 Hz, as the world records


def yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def make_frames(task: str = "rod-in-box") -> list[Frame]:
    """N_FRAMES frames at 25 Hz with every Panda link, both rods and the task's fixture."""
    frames = []
    for i in range(N_FRAMES):
        poses = {name: ((0.02 * k, 0.0, 0.1 + 0.005 * i), (0.0, 0.0, 0.0, 1.0)) for k, name in enumerate(LINK_FRAMES)}
        poses["rod0"] = ((0.5, 0.12 - 0.002 * i, 0.0115), yaw_q(0.3))
        poses["rod1"] = ((0.3, 0.15, 0.0115), yaw_q(-0.2))
        if task == "rod-in-drawer":
            front = drawer_front_closed()
            poses["drawer"] = ((front[0], front[1] - 0.001 * i, front[2]), (0.0, 0.0, 0.0, 1.0))
        frames.append(Frame(i * DT, poses, JOINT_NAMES, tuple([0.01] * 9)))
    return frames


def make_episode(path: Path, task: str = "rod-in-box", seed: int = 0, metadata: dict | None = None,
                 stats: dict | None = None) -> str:
    """make_frames' frames; two transitions with all models' predictions. `metadata` replaces the
    file's few keys, `stats` its plan's empty statistics."""
    frames = make_frames(task)
    drawer = drawer_front_closed() if task == "rod-in-drawer" else (0.0, 0.0, 0.0)
    s0 = State.from_parts([0.4, 0, 0.25, 0], [0.5, 0.12, 0.0115, 0.3], [0.3, 0.15, 0.0115, -0.2], 0.07, drawer).vec
    s1 = s0.copy()
    s1[0:3] = [0.5, 0.12, 0.0115]
    transitions = []
    for k, (a, b) in enumerate([(0, 15), (15, N_FRAMES - 1)]):
        skill = ("pick", "lift-and-drop")[k]
        preds = [ModelPrediction(m, s1 + 0.01 * (j + 1), 0.01 * (j + 1) + 0.001 * k, 0.002)
                 for j, m in enumerate(TASK_MODELS[task])]
        before = (s0, s1)[k]  # lift-and-drop starts with the hand at rod0
        transitions.append(Transition(k, skill, np.array([0.5, 0.12, 0.0115, 0.3]), before, s1, True, (b - a) * DT,
                                      a * DT, b * DT, preds))
    plan = PlanRecord("ours", True, [PlanStep(t.skill, t.params, "simulator", t.state_after) for t in transitions],
                      stats or {})
    metadata = metadata or {"task": task, "seed": seed, "planner": "ours", "goal_reached": False}
    return write_episode(path, metadata=metadata, frames=frames, transitions=transitions, plan=plan)


def make_run(run: Path, n: int = 2, task: str = "rod-in-box") -> Path:
    (run / "episodes").mkdir(parents=True)
    lines = []
    for i in range(n):
        f = f"episodes/episode_{i:06d}.mcap"
        sha = make_episode(run / f, task, seed=i)
        lines.append(json.dumps({"episode": i, "file": f, "task": task, "seed": i, "planner": "ours",
                                 "n_transitions": 2, "plan_found": True, "goal_reached": False, "sha256": sha}))
    (run / "manifest.jsonl").write_text("\n".join(lines) + "\n")
    return run


def make_mdes(root: Path, task: str = "rod-in-box") -> Path:
    """Hand-made MDEs (mde_helpers) for both skills with the simulator, sha256 recorded in meta.json."""
    for skill in ("pick", "lift-and-drop"):
        write_hand_mde(root, skill, "simulator", [task])
    return root


class Rrd:
    """Rows and sim_time values per entity of a saved recording."""

    def __init__(self, path: Path) -> None:
        reader = RrdReader(str(path))
        assert len(reader.recordings()) == 1
        self.static: dict[str, list[str]] = defaultdict(list)
        self.static_values: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        self.rows: dict[str, int] = defaultdict(int)
        self.times: dict[str, list[float]] = defaultdict(list)
        self.columns: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        for chunk in reader.stream().collect().stream():
            batch = chunk.to_record_batch()
            path = chunk.entity_path
            if chunk.is_static:
                self.static[path] += batch.schema.names
                for name in batch.schema.names:
                    self.static_values[path][name] += batch.column(name).to_pylist()
                continue
            self.rows[path] += chunk.num_rows
            if "sim_time" in batch.schema.names:
                self.times[path] += [t.total_seconds() for t in batch.column("sim_time").to_pylist()]
            for name in batch.schema.names:
                self.columns[path][name] += batch.column(name).to_pylist()

    def scalars(self, entity: str) -> list[float]:
        return [v[0] for v in self.columns[entity]["Scalars:scalars"]]


def test_run_recording_holds_scene_ghosts_and_deviation(tmp_path, monkeypatch, capsys):
    run = make_run(tmp_path / "RUN")
    out = tmp_path / "view.rrd"
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--save", str(out), "--quiet")
    assert code == 0, text
    assert text.splitlines() == ["2 episode(s), 4 transitions, 0 trial(s)",
                                 f"saved the recording to {out}; open it with: rerun {out}"]
    assert out.is_file() and not (tmp_path / "view.rrd.tmp").exists()
    rrd = Rrd(out)
    columns = {name for entity in rrd.columns.values() for name in entity}
    assert "sim_time" in columns and not {"log_time", "log_tick"} & columns  # the episodes' clock alone
    # the scene: links with meshes, rods with boxes, the box
    assert "Asset3D:blob" in rrd.static["/world/panda/panda_link3/mesh"]
    assert "Boxes3D:half_sizes" in rrd.static["/world/rod0/box"]
    # the URDF turns the right finger's mesh half a turn about z, the left one's not at all
    np.testing.assert_allclose(rrd.static_values["/world/panda/panda_rightfinger/mesh"]["Transform3D:quaternion"],
                               [[yaw_q(math.pi)]], atol=1e-7)
    assert "Transform3D:quaternion" not in rrd.static["/world/panda/panda_leftfinger/mesh"]
    assert "TransformAxes3D:axis_length" in rrd.static["/world/ee/axes"]  # the hand frame, as axes
    assert rrd.rows["/world/fixtures/box/walls"] == 1
    np.testing.assert_allclose(rrd.columns["/world/fixtures/box"]["Transform3D:translation"], [[[*BOX_CENTER, 0.0]]],
                               atol=1e-6)  # the box frame: its centre, on the floor, unturned
    assert rrd.columns["/world/fixtures/box"]["Transform3D:quaternion"] == [[[0.0, 0.0, 0.0, 1.0]]]
    # one time step per /tf frame; the second episode starts 1 s after the first ends
    times = sorted(set(rrd.times["/world/rod0"]))
    assert len(times) == 2 * N_FRAMES == rrd.rows["/world/rod0"]
    end = (N_FRAMES - 1) * DT
    assert times[N_FRAMES] == pytest.approx(end + 1.0)
    assert rrd.rows["/world/panda/panda_hand"] == 2 * N_FRAMES
    # ghosts: every model's predicted rods, per transition
    for m in TASK_MODELS["rod-in-box"]:
        assert rrd.rows[f"/world/predicted/{m}/rod0"] == 4
        assert rrd.rows[f"/world/predicted/{m}/rod1"] == 4
        assert rrd.scalars(f"/plots/deviation/{m}") == pytest.approx(
            [d for _ in range(2) for d in (0.01 * (TASK_MODELS["rod-in-box"].index(m) + 1),
                                           0.01 * (TASK_MODELS["rod-in-box"].index(m) + 1) + 0.001)])
    ghost_colors = rrd.columns["/world/predicted/simulator/rod0"]["Boxes3D:colors"][0]
    assert ghost_colors[0] & 0xFF < 255  # translucent (alpha in the low byte)
    assert "/plots/mde/simulator/predicted" not in rrd.rows  # no --mdes, no MDE plots


def test_episode_default_output_and_drawer(tmp_path, monkeypatch, capsys):
    ep = tmp_path / "episode_000007.mcap"
    make_episode(ep, "rod-in-drawer")
    code, text = run_cli(monkeypatch, capsys, "view", str(ep), "--quiet")
    assert code == 0, text
    out = tmp_path / "episode_000007.rrd"
    assert out.is_file() and str(out) in text  # says where it saved
    rrd = Rrd(out)
    assert rrd.rows["/world/drawer"] == N_FRAMES + 1  # the closed start pose, then every frame
    at_start = [i for i, t in enumerate(rrd.times["/world/drawer"]) if t == 0.0]  # the start pose and frame 0's
    assert len(at_start) == 2
    for i in at_start:
        np.testing.assert_allclose(rrd.columns["/world/drawer"]["Transform3D:translation"][i], [drawer_front_closed()],
                                   atol=1e-6)
        assert rrd.columns["/world/drawer"]["Transform3D:quaternion"][i] == [[0.0, 0.0, 0.0, 1.0]]
    assert "/world/fixtures/chest/walls" in rrd.rows
    for m in TASK_MODELS["rod-in-drawer"]:
        assert rrd.rows[f"/world/predicted/{m}/drawer"] == 2


def test_observed_states_and_ghosts_stand_where_and_when_the_episode_says(tmp_path, monkeypatch, capsys):
    """Each transition: the observed state at the skill's start and end, each model's prediction from the
    start on, on the run's timeline (the second episode 1 s after the first); a drawer's parts moved by
    the state's drawer front."""
    run = make_run(tmp_path / "RUN", n=2, task="rod-in-drawer")
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--save", str(tmp_path / "v.rrd"), "--quiet")
    assert code == 0, text
    rrd = Rrd(tmp_path / "v.rrd")
    starts = (0.0, (N_FRAMES - 1) * DT + 1.0)
    eps = [read_episode(run / f"episodes/episode_{i:06d}.mcap") for i in range(2)]
    steps = [(t0, tr) for t0, ep in zip(starts, eps) for tr in ep.transitions]
    observed = [(t0 + t, s) for t0, tr in steps for t, s in ((tr.t_start, tr.state_before), (tr.t_end, tr.state_after))]

    def at(entity: str, column: str) -> list[tuple[float, list[float]]]:
        return sorted(zip(rrd.times[entity], (v[0] for v in rrd.columns[entity][column]), strict=True),
                      key=lambda row: row[0])

    def close(got, want) -> None:
        assert [t for t, _ in got] == pytest.approx([t for t, _ in want])
        for (_, g), (_, w) in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, atol=1e-6)

    for i, rod in ((0, ROD0), (1, ROD1)):
        close(at(f"/world/observed/rod{i}", "Boxes3D:centers"), [(t, s[rod][:3]) for t, s in observed])
        close(at(f"/world/observed/rod{i}", "Boxes3D:quaternions"),  # a turn by the rod's yaw about z
              [(t, yaw_q(s[rod][3])) for t, s in observed])
    close(at("/world/observed/ee", "Points3D:positions"), [(t, s[EE][:3]) for t, s in observed])
    drawer_parts = np.asarray(drawer_parts_local()[1])
    for j, m in enumerate(TASK_MODELS["rod-in-drawer"]):
        assert all(tr.predictions[j].model == m for _, tr in steps)
        ghosts = [(t0 + tr.t_start, tr.predictions[j].predicted) for t0, tr in steps]
        close(at(f"/world/predicted/{m}/rod0", "Boxes3D:centers"), [(t, p[ROD0][:3]) for t, p in ghosts])
        got = rrd.columns[f"/world/predicted/{m}/drawer"]["Boxes3D:centers"]
        for g, (_, p) in zip(got, ghosts, strict=True):
            np.testing.assert_allclose(g, drawer_parts + p[DRAWER], atol=1e-6)
        assert rrd.times[f"/plots/deviation/{m}"] == pytest.approx([t0 + tr.t_end for t0, tr in steps])
    # the ghosts of a skill go when the next one starts, and those of an episode's last when the next episode
    # starts: one recursive clear of every model's ghosts each time
    clears = sorted(zip(rrd.times["/world/predicted"], rrd.columns["/world/predicted"]["Clear:is_recursive"],
                        strict=True), key=lambda row: row[0])
    assert clears == [(pytest.approx(t), [True]) for t in sorted([*starts, *(t0 + tr.t_start for t0, tr in steps)])]


def test_a_bare_folder_of_episodes_is_recorded_beside_itself(tmp_path, monkeypatch, capsys):
    run = make_run(tmp_path / "RUN")
    (run / "manifest.jsonl").unlink()  # episodes/ alone: a run all the same
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--quiet")
    assert code == 0, text
    assert (tmp_path / "RUN.rrd").is_file() and str(tmp_path / "RUN.rrd") in text  # RUN/ -> RUN.rrd, beside it
    assert len(set(Rrd(tmp_path / "RUN.rrd").times["/world/rod0"])) == 2 * N_FRAMES  # both episodes


def test_mdes_plot_predicted_true_and_dmax(tmp_path, monkeypatch, capsys):
    run = make_run(tmp_path / "RUN", n=1)
    mdes = make_mdes(tmp_path / "MDES")
    out = tmp_path / "v.rrd"
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--save", str(out), "--mdes", str(mdes), "--quiet")
    assert code == 0, text
    rrd = Rrd(out)
    # by hand (mde_helpers): pick from s0, d0 = |(0.4, 0) - (0.5, 0.12)| = sqrt(0.0244) > 0.125 and
    # d2 = |(0.5, 0.12) - (0.3, 0.15)| = sqrt(0.0409) < 0.25, so 0.01 + 0.2 (sqrt(0.0244) - 0.125);
    # lift-and-drop from s1, hand on rod0: d0 = 0, so 0.01 + 0.1 * 0.125
    assert rrd.scalars("/plots/mde/simulator/predicted") == pytest.approx(
        [0.01 + 0.2 * (math.sqrt(0.0244) - 0.125), 0.0225], abs=1e-6)
    assert rrd.scalars("/plots/mde/simulator/true") == pytest.approx([0.01, 0.011])
    assert rrd.scalars("/plots/mde/simulator/dmax") == pytest.approx(
        [DMAX["rod-in-box"]["pick"], DMAX["rod-in-box"]["lift-and-drop"]])
    assert "/plots/mde/analytical-pick-place/predicted" not in rrd.rows  # no MDE for that model


def test_eval_dir_search_tree(tmp_path, monkeypatch, capsys):
    ev = tmp_path / "EVAL"
    ev.mkdir()
    rng = np.random.default_rng(0)
    tree = [{"queue": q, "state": rng.uniform(0, 0.5, STATE_DIM).tolist()}
            for q in ["anchor"] * 5 + ["analytical-pick-place"] * 3]  # as pipe eval writes
    trials = [
        {"task": "rod-in-box", "method": "ours", "seed": 3, "plan_found": True, "goal_reached": True,
         "planning_time_s": 1.5, "model_evals": {"pick": {"simulator": 4}, "lift-and-drop": {"analytical-pick-place": 9}},
         "plan": [], "executed": [], "tree": tree},
        {"task": "rod-in-box", "method": "simulator-only", "seed": 3, "plan_found": False, "goal_reached": False,
         "planning_time_s": 9.0, "model_evals": {"pick": {"simulator": 30}, "lift-and-drop": {"simulator": 12}},
         "plan": [], "executed": []},  # no tree recorded
    ]
    (ev / "trials.jsonl").write_text("".join(json.dumps(t) + "\n" for t in trials) + '{"task": "cut')
    out = tmp_path / "e.rrd"
    code, text = run_cli(monkeypatch, capsys, "view", str(ev), "--save", str(out), "--quiet")
    assert code == 0, text
    assert "2 trial(s), 1 search tree(s) of 8 expanded states" in text
    rrd = Rrd(out)
    pts = rrd.static["/search/rod-in-box/ours/seed_3/queue_anchor/target_rod"]
    assert "Points3D:positions" in pts and "Points3D:colors" in pts
    assert len(rrd.static_values["/search/rod-in-box/ours/seed_3/queue_anchor/target_rod"]["Points3D:positions"][0]) == 5
    assert len(rrd.static_values["/search/rod-in-box/ours/seed_3/queue_analytical-pick-place/ee"]["Points3D:positions"][0]) == 3
    # each node where its state puts the target rod and the hand, in its queue's colour
    for queue, nodes in (("anchor", tree[:5]), ("analytical-pick-place", tree[5:])):
        base = f"/search/rod-in-box/ours/seed_3/queue_{queue}"
        for part, sl in (("target_rod", ROD0), ("ee", EE)):
            np.testing.assert_allclose(rrd.static_values[f"{base}/{part}"]["Points3D:positions"][0],
                                       [n["state"][sl][:3] for n in nodes], atol=1e-6)
        r, g, b = ANCHOR_COLOR if queue == "anchor" else MODEL_COLORS[queue]
        rgba = (r << 24) | (g << 16) | (b << 8) | 255  # rerun packs a colour into one integer
        assert set(rrd.static_values[f"{base}/target_rod"]["Points3D:colors"][0]) == {rgba}
        for part in ("target_rod", "ee"):  # a node is a dot, well inside a rod's width, so a tree stays legible
            assert 0 < max(rrd.static_values[f"{base}/{part}"]["Points3D:radii"][0]) < ROD_WIDTH / 2
    _, centre = box_parts_world()
    np.testing.assert_allclose(rrd.static_values["/search/rod-in-box/fixtures"]["Boxes3D:centers"][0],
                               np.asarray(centre) + [*BOX_CENTER, 0.0], atol=1e-6)  # the box where the world has it
    assert not any("/search/rod-in-box/simulator-only" in e for e in rrd.static)
    assert rrd.scalars("/plots/eval/rod-in-box/simulator-only/planning_time_s") == [9.0]
    assert rrd.scalars("/plots/eval/rod-in-box/ours/model_evals/analytical-pick-place") == [9.0]
    assert rrd.scalars("/plots/eval/rod-in-box/simulator-only/model_evals/simulator") == [42.0]
    mdes = make_mdes(tmp_path / "MDES")  # plotted for episodes alone: with trials they would be ignored
    code, text = run_cli(monkeypatch, capsys, "view", str(ev), "--save", str(tmp_path / "m.rrd"), "--mdes", str(mdes))
    assert (code, text) == (2, f"error: --mdes {mdes}: {ev} holds trials, no episodes, and the MDE plots are of "
                               "episodes' deviations; give --mdes with a run directory or an episode .mcap\n")
    assert not (tmp_path / "m.rrd").exists()


@pytest.mark.parametrize("case", ["missing", "not-mcap", "corrupt", "empty-dir", "missing-file-in-run"])
def test_bad_paths_are_user_errors(case, tmp_path, monkeypatch, capsys):
    path = tmp_path / "thing.mcap"
    if case == "not-mcap":
        path.write_text("hello, I am text\n")
    elif case == "corrupt":
        make_episode(path)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif case == "empty-dir":
        path = tmp_path / "empty"
        path.mkdir()
    elif case == "missing-file-in-run":
        path = make_run(tmp_path / "RUN", n=2)
        (path / "episodes/episode_000001.mcap").unlink()
    out = tmp_path / "o.rrd"
    code, text = run_cli(monkeypatch, capsys, "view", str(path), "--save", str(out), "--quiet")
    assert code == 2, text
    assert text.startswith("error: ") and text.strip().count("\n") == 0 and "Traceback" not in text
    assert str(path.name) in text
    assert not out.exists() and not (tmp_path / "o.rrd.tmp").exists()


def test_save_needs_rrd_suffix(tmp_path, monkeypatch, capsys):
    ep = tmp_path / "e.mcap"
    make_episode(ep)
    code, text = run_cli(monkeypatch, capsys, "view", str(ep), "--save", str(tmp_path / "x.png"))
    assert code == 2 and ".rrd" in text


def test_save_and_mdes_are_checked_before_anything_is_read(tmp_path):
    from pipeline.view.rerun import ViewRequest
    from planner.errors import UserError

    (tmp_path / "dir.rrd").mkdir()
    (tmp_path / "f").write_text("")
    for kwargs, message in (
            ({"save": tmp_path / "x.png"}, f"--save {tmp_path / 'x.png'}: the recording file must end in .rrd"),
            ({"save": tmp_path / "dir.rrd"}, f"--save {tmp_path / 'dir.rrd'} is a directory; give a file name ending "
                                             "in .rrd"),
            ({"save": tmp_path / "f" / "sub" / "v.rrd"}, f"--save {tmp_path / 'f' / 'sub' / 'v.rrd'} lies under "
                                                         f"{tmp_path / 'f'}, which is a file; choose another path"),
            ({"mdes": tmp_path / "f"}, f"--mdes {tmp_path / 'f'} is not a directory; give the directory written by "
                                       "`pipe train`"),
            ({"mdes": tmp_path / "none"}, "is not a directory")):
        with pytest.raises(UserError) as e:
            ViewRequest(path=tmp_path / "RUN", **kwargs)
        assert message in str(e.value)
    assert ViewRequest(path=tmp_path / "RUN", save=tmp_path / "new" / "v.rrd", mdes=tmp_path).spawn is False


def test_a_viewer_that_cannot_start_is_one_line_and_leaves_no_recording(tmp_path, monkeypatch, capsys):
    import rerun as rr

    def no_display(self, **kwargs):
        raise RuntimeError("Failed to spawn the viewer: no display\nmore detail")

    monkeypatch.setattr(rr.RecordingStream, "spawn", no_display)
    run = make_run(tmp_path / "RUN", n=1)
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--spawn", "--quiet")
    assert code == 2 and text.strip() == ("error: could not start the rerun viewer (RuntimeError: Failed to spawn "
                                          "the viewer: no display); use --save FILE.rrd instead")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RUN"]


def test_a_recording_that_cannot_be_streamed_is_one_line_and_leaves_no_file(tmp_path, monkeypatch, capsys):
    import rerun as rr

    def gone(self, *args, **kwargs):
        raise RuntimeError("the viewer went away\nconnection reset")

    monkeypatch.setattr(rr.RecordingStream, "spawn", lambda self, **kwargs: None)
    monkeypatch.setattr(rr.RecordingStream, "flush", gone)
    run = make_run(tmp_path / "RUN", n=1)
    out = tmp_path / "v.rrd"
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--spawn", "--save", str(out), "--quiet")
    assert code == 2 and text.strip() == ("error: could not stream to the rerun viewer (the viewer went away); use "
                                          "--save FILE.rrd instead")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RUN"]  # neither the recording nor its temporary


def test_a_recording_that_cannot_be_written_names_its_file_and_leaves_none(tmp_path, monkeypatch, capsys):
    import rerun as rr

    def full(self, *args, **kwargs):  # what rerun raises when its file sink failed (a full disk)
        raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rr.RecordingStream, "flush", full)
    run = make_run(tmp_path / "RUN", n=1)
    out = tmp_path / "v.rrd"
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--save", str(out), "--quiet")
    assert code == 1 and text.strip() == (f"error: could not write the recording (File-writer thread shut down "
                                          f"prematurely): {out}; nothing half-written is left: files finished "
                                          "before are kept whole; rerun the same command")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RUN"]


@pytest.mark.parametrize("save", [False, True])
def test_a_recording_whose_folder_is_not_writable_is_refused_before_anything_is_read(tmp_path, monkeypatch,
                                                                                     capsys, save):
    from pipeline.view import rerun

    shared = tmp_path / "share"  # a read-only share holding the run (root may write anywhere else)
    run = make_run(shared / "RUN", n=1)
    monkeypatch.setattr(os, "access", lambda path, mode: Path(path) != shared)
    from planner.errors import UserError

    def reading(*args, **kwargs):
        raise UserError("reading the episodes")

    monkeypatch.setattr(rerun, "_log_episodes", reading)
    args = ["--save", str(shared / "v.rrd")] if save else []
    code, text = run_cli(monkeypatch, capsys, "view", str(run), *args, "--quiet")
    where = f"--save {shared / 'v.rrd'}" if save else f"the recording next to {run} ({shared / 'RUN.rrd'})"
    assert (code, text.strip()) == (2, f"error: {where}: {shared} is not writable; give --save FILE.rrd in a "
                                       "writable folder")
    assert sorted(p.name for p in shared.iterdir()) == ["RUN"]
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--save", str(tmp_path / "v.rrd"), "--quiet")
    assert (code, text.strip()) == (2, "error: reading the episodes")  # a writable folder: it goes on


def test_spawn_and_save_both_stream_the_recording_and_write_its_file(tmp_path, monkeypatch, capsys):
    import rerun as rr

    viewer = tmp_path / "viewer.rrd"  # what the spawned viewer would receive, caught in a file
    monkeypatch.setattr(rr.RecordingStream, "spawn", lambda self, **kwargs: None)
    monkeypatch.setattr(rr, "GrpcSink", lambda: rr.FileSink(str(viewer)))
    run = make_run(tmp_path / "RUN", n=1)
    out = tmp_path / "new" / "folder" / "v.rrd"  # folders made as needed
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--spawn", "--save", str(out), "--quiet")
    assert code == 0, text
    assert f"saved the recording to {out}" in text and "streamed to the rerun viewer" in text
    assert sorted(p.name for p in out.parent.iterdir()) == ["v.rrd"]  # no temporary left beside it
    assert Rrd(out).rows == Rrd(viewer).rows and Rrd(out).rows["/plots/deviation/simulator"] == 2


def test_a_run_of_both_tasks_clears_the_box_for_the_chest_and_names_every_series(tmp_path, monkeypatch, capsys):
    run = tmp_path / "RUN"
    (run / "episodes").mkdir(parents=True)  # episodes alone, taken in file order: the box's, then the chest's
    make_episode(run / "episodes/episode_000000.mcap", "rod-in-box", seed=0)
    make_episode(run / "episodes/episode_000001.mcap", "rod-in-drawer", seed=1)
    code, text = run_cli(monkeypatch, capsys, "view", str(run), "--save", str(tmp_path / "v.rrd"), "--quiet")
    assert code == 0, text
    rrd = Rrd(tmp_path / "v.rrd")
    second = (N_FRAMES - 1) * DT + 1.0
    for entity in ("/world/fixtures", "/world/drawer"):  # the box goes (and any drawer) when the chest comes
        cleared = [t for t, c in zip(rrd.times[entity], rrd.columns[entity].get("Clear:is_recursive", []))
                   if c == [True]]
        assert cleared == [pytest.approx(second)], entity
    assert rrd.times["/world/fixtures/chest/walls"] == [pytest.approx(second)]
    for task in ("rod-in-box", "rod-in-drawer"):
        for m in TASK_MODELS[task]:  # each model's series named once, in its colour
            assert rrd.static_values[f"/plots/deviation/{m}"]["SeriesLines:names"] == [[m]]
    logs = [line for rows in rrd.columns["/log"]["TextLog:text"] for line in rows]
    assert logs[0] == "episode_000000: rod-in-box, seed 0, planner ours, plan found True, goal reached False, 2 skills"
    assert logs[1] == ("0: pick [0.500 0.120 0.011 0.300] terminated=True; deviation simulator 0.010 m, "
                       "analytical-pick-place 0.020 m")  # each model's deviation, as plotted
    assert logs[3].startswith("episode_000001: rod-in-drawer, seed 1, ")


@pytest.mark.parametrize("last", ["frame", "skill"])
def test_an_episode_ends_at_its_last_frame_or_its_last_skills_end_whichever_is_later(tmp_path, last):
    """The next episode of a run is laid after both: an imported episode's /tf may stop before its last skill ends."""
    import rerun as rr

    from pipeline.view.episode import EpisodeLogger

    path = tmp_path / "e.mcap"
    make_episode(path)
    ep = read_episode(path)
    frames = make_frames()  # the last at (N_FRAMES - 1) DT, where the last skill ends too
    if last == "frame":
        ep.transitions[:] = ep.transitions[:1]  # the last skill ends at 15 DT
    else:
        frames = frames[:30]  # the last frame at 29 DT
    rec = rr.RecordingStream("test-view")
    rec.save(str(tmp_path / "v.rrd"))
    assert EpisodeLogger(rec).log_episode("e", ep, frames, 2.0) == pytest.approx(2.0 + (N_FRAMES - 1) * DT)
