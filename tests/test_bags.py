"""`pipe import-bag` / `pipe export-bag`: synthetic ROS 1 and rosbag2 recordings in, rosbag2 out, round trip."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from pipeline.bags.mapping import MappingError, mapping_from_dict
from pipeline.runs.checker import check_episode
from pipeline.runs.reader import read_episode, read_frames
from pipeline.runs.typestore import TF_MESSAGE
from pipeline.runs.writer import write_episode
from pipeline.runs.manifest import read_manifest
from planner.constants import TASK_MODELS
from planner.deviation import deviation
from planner.errors import UserError
from planner.models.base import make_model
from planner.records import Frame, ModelPrediction, PlanRecord, Transition
from planner.state import State
from planner.tasks import Task
from planner.world.scene import JOINT_NAMES, drawer_front_closed, ee_quat, rod_quat

BASE_NS = 1_700_000_000 * 10**9  # a wall-clock epoch, as a real recording has
RATE_HZ = 25
FINGERS = JOINT_NAMES[-2:]
ARM = JOINT_NAMES[:7]


# --------------------------------------------------------------------------- synthetic motion


def box_keyframes() -> tuple[list[tuple[float, State]], list[tuple[str, list[float], float, float]]]:
    """RodInBox: Pick rod0, then LiftAndDrop it into the box. States held between skills."""
    s0 = State.from_parts([0.40, 0.0, 0.25, 0.0], [0.50, 0.12, 0.0115, 0.3], [0.30, 0.15, 0.0115, -0.2], 0.07)
    pick = [0.50, 0.12, 0.0115, 0.3 - math.pi / 2]
    s1 = s0.with_vec(slice(0, 4), pick).replace(gripper_width=0.023)
    drop = [0.43, -0.127, 0.18, 0.0]
    # dropped with the hand at yaw 0, the rod lies across it (yaw -pi/2, a half turn from pi/2): along the box
    s2 = s1.with_vec(slice(0, 4), drop).with_vec(slice(4, 8), [0.43, -0.127, 0.0115, -math.pi / 2]).replace(
        gripper_width=0.07)
    keys = [(0.0, s0), (1.0, s0), (2.0, s1), (2.5, s1), (4.0, s2), (5.0, s2)]
    skills = [("pick", pick, 1.0, 2.0), ("lift-and-drop", drop, 2.5, 4.0)]
    return keys, skills


def drawer_keyframes():
    """RodInDrawer: OpenDrawer, then Pick rod0."""
    front = list(drawer_front_closed())
    s0 = State.from_parts([0.40, 0.0, 0.25, 0.0], [0.40, -0.25, 0.0115, 0.1], [0.30, -0.22, 0.0115, 0.5], 0.07, front)
    open_ = [front[0] + 0.01, front[1] + 0.02, 0.045, 0.0, front[1] - 0.13]
    s1 = s0.with_vec(slice(0, 4), [open_[0], open_[4], open_[2], 0.0]).with_vec(
        slice(13, 16), [front[0], front[1] - 0.15, front[2]])
    pick = [0.40, -0.25, 0.0115, 0.1 - math.pi / 2]
    s2 = s1.with_vec(slice(0, 4), pick).replace(gripper_width=0.023)
    keys = [(0.0, s0), (0.8, s0), (2.0, s1), (2.4, s1), (3.6, s2), (4.4, s2)]
    skills = [("open-drawer", open_, 0.8, 2.0), ("pick", pick, 2.4, 3.6)]
    return keys, skills


def state_at(keys: list[tuple[float, State]], t: float) -> np.ndarray:
    """Piecewise-linear motion through the keyframes (rod yaws never wrap in these scenes)."""
    times = [k[0] for k in keys]
    vecs = np.stack([k[1].vec for k in keys])
    return np.array([np.interp(t, times, vecs[:, j]) for j in range(vecs.shape[1])])


def sample_times(keys) -> list[int]:
    """Sample stamps in ns from the bag's start, exactly on the skill event times."""
    end_ns = round(keys[-1][0] * 1e9)
    return list(range(0, end_ns + 1, 10**9 // RATE_HZ))


def expected_states(keys, skills) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(state_at(keys, t0), state_at(keys, t1)) for _, _, t0, t1 in skills]


# --------------------------------------------------------------------------- bag writers


class Msgs:
    """Message builders for one typestore (ROS 1 Noetic or ROS 2 Humble)."""

    def __init__(self, store, ros1: bool) -> None:
        self.ts, self.T, self.ros1 = store, store.types, ros1

    def serialize(self, msg, typ: str) -> bytes:
        return bytes(self.ts.serialize_ros1(msg, typ) if self.ros1 else self.ts.serialize_cdr(msg, typ))

    def header(self, t_ns: int, frame: str = "world"):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        kw = {"seq": 0} if self.ros1 else {}
        return self.T["std_msgs/msg/Header"](**kw, stamp=stamp, frame_id=frame)

    def pose(self, t_ns: int, xyz, q):
        T = self.T
        return T["geometry_msgs/msg/PoseStamped"](header=self.header(t_ns), pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))

    def tf(self, t_ns: int, frames: dict[str, tuple]):
        T = self.T
        return T[TF_MESSAGE](transforms=[T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t_ns), child_frame_id=name, transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))
            for name, (p, q) in frames.items()])

    def joints(self, t_ns: int, width: float):
        names = [*ARM, *FINGERS]
        pos = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.78, width / 2, width / 2])
        return self.T["sensor_msgs/msg/JointState"](header=self.header(t_ns, ""), name=names, position=pos,
                                                   velocity=np.zeros(0), effort=np.zeros(0))

    def string(self, text: str):
        return self.T["std_msgs/msg/String"](data=text)

    def float64(self, x: float):
        return self.T["std_msgs/msg/Float64"](data=float(x))


def events_for(skills, drop_last_end: bool = False) -> list[tuple[int, str]]:
    out = []
    for name, params, t0, t1 in skills:
        out.append((round(t0 * 1e9), json.dumps({"event": "start", "skill": name, "params": params})))
        out.append((round(t1 * 1e9), json.dumps({"event": "end", "skill": name})))
    return out[:-1] if drop_last_end else out


def box_messages(keys, skills, msgs: Msgs, drop_last_end: bool = False) -> list[tuple[str, str, int, object]]:
    """(topic, type, t_ns, msg): PoseStamped ee/rods, Float64 width, String skill events."""
    out = []
    for t in sample_times(keys):
        s = State(state_at(keys, t * 1e-9))
        out.append(("/franka/ee_pose", "geometry_msgs/msg/PoseStamped", t, msgs.pose(BASE_NS + t, s.ee[:3], ee_quat(s.ee[3]))))
        for i in (0, 1):
            r = s.rod(i)
            out.append((f"/mocap/rod{i}", "geometry_msgs/msg/PoseStamped", t, msgs.pose(BASE_NS + t, r[:3], rod_quat(r[3]))))
        out.append(("/gripper/width", "std_msgs/msg/Float64", t, msgs.float64(s.gripper_width)))
    for t, text in events_for(skills, drop_last_end):
        out.append(("/skill_events", "std_msgs/msg/String", t, msgs.string(text)))
    return out


def drawer_messages(keys, skills, msgs: Msgs, drop_last_end: bool = False):
    """ee from a TFMessage (child frame), rods and drawer PoseStamped, JointState gripper, String events."""
    out = []
    for t in sample_times(keys):
        s = State(state_at(keys, t * 1e-9))
        out.append(("/tf", TF_MESSAGE, t, msgs.tf(BASE_NS + t, {
            "panda_link0": ((0, 0, 0), (0, 0, 0, 1)), "tcp": (s.ee[:3], ee_quat(s.ee[3]))})))
        for i in (0, 1):
            r = s.rod(i)
            out.append((f"/mocap/rod{i}", "geometry_msgs/msg/PoseStamped", t, msgs.pose(BASE_NS + t, r[:3], rod_quat(r[3]))))
        out.append(("/mocap/drawer", "geometry_msgs/msg/PoseStamped", t, msgs.pose(BASE_NS + t, s.drawer, (0, 0, 0, 1))))
        out.append(("/franka/joint_states", "sensor_msgs/msg/JointState", t, msgs.joints(BASE_NS + t, s.gripper_width)))
    for t, text in events_for(skills, drop_last_end):
        out.append(("/skill_events", "std_msgs/msg/String", t, msgs.string(text)))
    return out


def write_ros1(path: Path, messages) -> Path:
    msgs = Msgs(get_typestore(Stores.ROS1_NOETIC), ros1=True)
    with Writer1(path) as w:
        conns = {}
        for topic, typ, t, msg in sorted(messages, key=lambda m: m[2]):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=msgs.ts)
            w.write(conns[topic], BASE_NS + t, msgs.serialize(msg, typ))
    return path


def write_ros2(path: Path, messages, storage=StoragePlugin.SQLITE3, latency_ns: int = 0) -> Path:
    """`latency_ns`: how much later than its header stamp a stamped message is received (logged)."""
    msgs = Msgs(get_typestore(Stores.ROS2_HUMBLE), ros1=False)
    logged = [(topic, typ, t + (latency_ns if hasattr(msg, "header") or typ == TF_MESSAGE else 0), msg)
              for topic, typ, t, msg in messages]
    with Writer2(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, typ, t, msg in sorted(logged, key=lambda m: m[2]):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=msgs.ts)
            w.write(conns[topic], BASE_NS + t, msgs.serialize(msg, typ))
    return path


BOX_MAPPING = """
task = "rod-in-box"

[topics]
ee = "/franka/ee_pose"
rod0 = "/mocap/rod0"
rod1 = "/mocap/rod1"
gripper = "/gripper/width"

[skills]
topic = "/skill_events"
"""

DRAWER_MAPPING = """
task = "rod-in-drawer"
time = "header"

[topics]
ee = { topic = "/tf", child_frame = "tcp" }
rod0 = "/mocap/rod0"
rod1 = "/mocap/rod1"
drawer = "/mocap/drawer"
gripper = { topic = "/franka/joint_states", joints = ["panda_finger_joint1", "panda_finger_joint2"] }

[skills]
topic = "/skill_events"
"""


def write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- CLI




def import_cli(monkeypatch, capsys, bag: Path, mapping: Path, out: Path) -> tuple[int, str]:
    return run_cli(monkeypatch, capsys, "import-bag", str(bag), "--mapping", str(mapping), "--out", str(out), "--quiet")


def assert_nothing_written(out: Path) -> None:
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")], "temporary dir left behind"


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def box_run(tmp_path_factory) -> tuple[Path, Path]:
    """A ROS 1 bag of the RodInBox scene imported through the CLI entry point."""
    from pipeline.bags.importer import ImportRequest, import_bags

    root = tmp_path_factory.mktemp("box")
    keys, skills = box_keyframes()
    bag = write_ros1(root / "robot.bag", box_messages(keys, skills, Msgs(get_typestore(Stores.ROS1_NOETIC), True)))
    mapping = write_text(root / "mapping.toml", BOX_MAPPING)
    import_bags(ImportRequest((bag,), mapping, root / "RUN"))
    return root / "RUN", bag


def check_imported(run: Path, task: str, keys, skills) -> None:
    entries, bad = read_manifest(run)
    assert bad == 0 and len(entries) == 1
    e = entries[0]
    assert (e["task"], e["planner"], e["n_transitions"], e["episode"]) == (task, "imported", len(skills), 0)
    goal = bool(Task(task).is_goal(State(expected_states(keys, skills)[-1][1])))
    assert (e["plan_found"], e["goal_reached"], e["skills"]) == (True, goal, [name for name, *_ in skills])
    path = run / e["file"]
    issues = check_episode(path)
    assert not [i for i in issues if i.severity == "error"], issues
    assert not [i for i in issues if i.code == "tf-rate"], issues  # 25 Hz pose topics give 25 Hz /tf
    ep = read_episode(path)
    assert ep.metadata["source"] == "import-bag" and ep.metadata["mapping"]["task"] == task
    assert ep.metadata["schema_version"] >= 1 and "source_bag" in ep.metadata
    md = ep.metadata
    assert (md["seed"], md["episode"], md["planner"], md["plan_found"], md["goal_reached"]) == (0, 0, "imported", True,
                                                                                               goal)
    assert md["time_origin_ns"] == BASE_NS  # the recording's first sample (or stamp) is t = 0
    assert (ep.plan.method, ep.plan.plan_found, ep.plan.stats) == ("imported", True,
                                                                    {"source": "import-bag", "n_skills": len(skills)})
    assert [(st.skill, st.model) for st in ep.plan.steps] == [(name, "imported") for name, *_ in skills]
    for st, tr in zip(ep.plan.steps, ep.transitions, strict=True):
        np.testing.assert_array_equal(st.predicted, tr.state_after)
    t = Task(task)
    for tr, (name, params, t0, t1), (before, after) in zip(ep.transitions, skills, expected_states(keys, skills), strict=True):
        assert tr.skill == name
        np.testing.assert_allclose(tr.params, params, atol=1e-12)
        np.testing.assert_allclose(tr.state_before, before, atol=1e-6)
        np.testing.assert_allclose(tr.state_after, after, atol=1e-6)
        assert (tr.t_start, tr.t_end, tr.exec_time_s) == pytest.approx((t0, t1, t1 - t0), abs=1e-9)
        assert [p.model for p in tr.predictions] == list(TASK_MODELS[task])
        for p in tr.predictions:
            assert p.deviation == pytest.approx(float(deviation(p.predicted, tr.state_after)), abs=1e-12)
            assert p.compute_time_s > 0
            if p.model != "simulator":  # analytical models: recompute them here
                pred = make_model(p.model, t).predict_batch(name, tr.state_before[None], tr.params[None])[0]
                np.testing.assert_allclose(p.predicted, pred, atol=1e-12)
                assert p.deviation == pytest.approx(float(deviation(pred, after)), abs=1e-6)
    frames = read_frames(path)
    assert {"ee", "rod0", "rod1"} <= set(frames[0].poses)
    assert len(frames) == len(sample_times(keys))


# --------------------------------------------------------------------------- tests


def test_ros1_bag_imports_into_a_checked_run(box_run):
    run, _bag = box_run
    keys, skills = box_keyframes()
    check_imported(run, "rod-in-box", keys, skills)
    ep = read_episode(run / "episodes/episode_000000.mcap")
    sim = next(p for p in ep.transitions[0].predictions if p.model == "simulator")
    direct = make_model("simulator", Task("rod-in-box")).predict_batch("pick", ep.transitions[0].state_before[None],
                                                                      ep.transitions[0].params[None])[0]
    np.testing.assert_allclose(sim.predicted, direct, atol=1e-9)  # the simulator model is deterministic
    assert ep.transitions[0].terminated and ep.transitions[1].terminated  # the hand reached the commanded poses
    assert ep.metadata["goal_reached"] is True  # rod0 dropped into the box: the last transition's state


def test_rosbag2_with_tf_jointstate_and_header_time(tmp_path, monkeypatch, capsys):
    keys, skills = drawer_keyframes()
    bag = write_ros2(tmp_path / "robot_bag", drawer_messages(keys, skills, Msgs(get_typestore(Stores.ROS2_HUMBLE), False)))
    mapping = write_text(tmp_path / "mapping.toml", DRAWER_MAPPING)
    code, out = import_cli(monkeypatch, capsys, bag, mapping, tmp_path / "RUN")
    assert code == 0, out
    assert "1 episode(s), 2 transitions" in out
    check_imported(tmp_path / "RUN", "rod-in-drawer", keys, skills)
    frames = read_frames(tmp_path / "RUN/episodes/episode_000000.mcap")
    assert frames[0].joint_names == (*ARM, *FINGERS)  # the bag's own joint states pass through


def test_header_time_is_the_stamp_not_the_arrival(tmp_path, monkeypatch, capsys):
    """Poses received 0.2 s after they were stamped: `time = "header"` reads them at their stamps (the
    motion as it was), the default log time at their arrival (the motion 0.2 s late)."""
    keys, skills = drawer_keyframes()
    bag = write_ros2(tmp_path / "late_bag", drawer_messages(keys, skills, Msgs(get_typestore(Stores.ROS2_HUMBLE), False)),
                     latency_ns=200_000_000)
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", DRAWER_MAPPING), tmp_path / "RUN")
    assert code == 0, out
    check_imported(tmp_path / "RUN", "rod-in-drawer", keys, skills)
    by_log = write_text(tmp_path / "log.toml", DRAWER_MAPPING.replace('time = "header"\n', ""))
    code, out = import_cli(monkeypatch, capsys, bag, by_log, tmp_path / "LOG")
    assert code == 0, out
    ep = read_episode(tmp_path / "LOG/episodes/episode_000000.mcap")
    late = State(state_at(keys, skills[0][3] - 0.2)).vec  # at the open's end, what the poses said 0.2 s before
    np.testing.assert_allclose(ep.transitions[0].state_after[:3], late[:3], atol=1e-6)
    assert np.abs(ep.transitions[0].state_after - expected_states(keys, skills)[0][1]).max() > 0.01


def test_append_adds_an_episode(box_run, tmp_path):
    from pipeline.bags.importer import ImportRequest, import_bags

    run, bag = box_run
    copy = tmp_path / "RUN"
    shutil.copytree(run, copy)
    mapping = write_text(tmp_path / "m.toml", BOX_MAPPING)
    with pytest.raises(UserError, match="already exists"):
        ImportRequest((bag,), mapping, copy)
    # the same recording is imported once: by its path, by its content in a copy, or twice in one call
    for again in ((bag,), (shutil.copy(bag, tmp_path / "copy.bag"),)):
        with pytest.raises(UserError, match="already imported .episode 0 of"):
            import_bags(ImportRequest(again, mapping, copy, append=True))
    assert [e["episode"] for e in read_manifest(copy)[0]] == [0]  # nothing written
    other = tmp_path / "other.bag"
    other.write_bytes(Path(bag).read_bytes() + b"\0")  # another recording (a trailing byte no reader sees)
    with pytest.raises(UserError, match="already imported .another of the bags given"):
        import_bags(ImportRequest((other, other), mapping, copy, append=True))
    from pipeline.bags import importer

    def interrupted(*_):
        raise KeyboardInterrupt  # after the episode file, before the manifest lists it

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(importer, "write_manifest", interrupted)
        with pytest.raises(KeyboardInterrupt):
            import_bags(ImportRequest((other,), mapping, copy, append=True))
    assert [e["episode"] for e in read_manifest(copy)[0]] == [0]  # the run as it was
    import_bags(ImportRequest((other,), mapping, copy, append=True))  # the same import again: not refused
    assert (copy / "broken" / "episode_000001.mcap").is_file()  # the unlisted file of the first attempt
    entries, _ = read_manifest(copy)
    assert [e["episode"] for e in entries] == [0, 1]
    assert read_episode(copy / entries[1]["file"]).metadata["episode"] == 1
    assert not [i for i in check_episode(copy / entries[1]["file"]) if i.severity == "error"]
    third = tmp_path / "third.bag"
    third.write_bytes(Path(bag).read_bytes() + b"\0\0")
    import_bags(ImportRequest((third,), mapping, copy, append=True))  # numbered after the highest
    assert [(e["episode"], e["file"]) for e in read_manifest(copy)[0]] == [
        (i, f"episodes/episode_{i:06d}.mcap") for i in range(3)]


def test_recordings_imported_together_are_numbered_in_order_and_the_models_closed(box_bag, tmp_path, monkeypatch):
    from pipeline.bags.importer import ImportRequest, import_bags
    from planner.planning import ModelPool

    closed = []
    close = ModelPool.close
    monkeypatch.setattr(ModelPool, "close", lambda self: (closed.append(self), close(self)))
    other = tmp_path / "other.bag"
    other.write_bytes(box_bag.read_bytes() + b"\0")  # another recording of the same motion
    import_bags(ImportRequest((box_bag, other), write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN"))
    entries = read_manifest(tmp_path / "RUN")[0]
    assert [(e["episode"], Path(e["source_bag"]).name) for e in entries] == [(0, "robot.bag"), (1, "other.bag")]
    assert len(closed) == 1  # the import's own simulator pool, once its predictions are made


def test_a_mapping_that_is_a_directory_or_missing_is_named_as_such(tmp_path):
    from pipeline.bags.mapping import load_mapping

    with pytest.raises(MappingError, match=f"mapping file {tmp_path} is a directory; give the mapping's TOML file"):
        load_mapping(tmp_path)
    with pytest.raises(MappingError, match="mapping file .*none.toml not found"):
        load_mapping(tmp_path / "none.toml")


def test_append_into_a_collected_run_is_refused_naming_what_the_run_is(box_bag, tmp_path):
    from pipeline.bags.importer import ImportRequest, import_bags
    from pipeline.runs.run_dir import RUN_INFO
    from planner.constants import SCHEMA_VERSION

    out = tmp_path / "RUN"
    out.mkdir()
    (out / RUN_INFO).write_text(json.dumps({"schema_version": SCHEMA_VERSION, "task": "rod-in-box", "seed": 0,
                                            "methods": ["simulator-only"], "mdes": None}))
    with pytest.raises(UserError) as e:
        import_bags(ImportRequest((box_bag,), write_text(tmp_path / "m.toml", BOX_MAPPING), out, append=True))
    assert str(e.value) == (f"{out} is a run `pipe collect` made; --append adds recordings only to a run of "
                            "`pipe import-bag`: choose another --out")
    assert sorted(p.name for p in out.iterdir()) == [RUN_INFO]


def test_append_into_a_folder_that_is_no_run_yet_starts_at_episode_0(box_bag, tmp_path):
    from pipeline.bags.importer import ImportRequest, import_bags

    out = tmp_path / "RUN"
    out.mkdir()
    (out / "notes.txt").write_text("the robot's recordings of Monday")
    import_bags(ImportRequest((box_bag,), write_text(tmp_path / "m.toml", BOX_MAPPING), out, append=True))
    assert [e["episode"] for e in read_manifest(out)[0]] == [0]
    assert (out / "notes.txt").read_text() == "the robot's recordings of Monday"


# the mapping of a bag written by `pipe export-bag` (or of a run's episode file): its own topics
EXPORTED_MAPPING = """
task = "rod-in-box"
[topics]
ee = { topic = "/tf", child_frame = "ee" }
rod0 = { topic = "/tf", child_frame = "rod0" }
rod1 = { topic = "/tf", child_frame = "rod1" }
gripper = "/joint_states"
[skills]
topic = "/mde/transition"
"""


def test_export_then_import_round_trips_transitions(box_run, tmp_path, monkeypatch, capsys):
    run, _ = box_run
    out = tmp_path / "exported"
    code, text = run_cli(monkeypatch, capsys, "export-bag", str(run), "--out", str(out), "--quiet")
    assert code == 0, text
    assert (out / "metadata.yaml").is_file() and (out / "exported.mcap").is_file()
    with AnyReader([out]) as r:
        assert {"/tf", "/joint_states", "/mde/transition", "/mde/plan"} <= set(r.topics)
        assert r.topics["/mde/transition"].msgtype == "mde_msgs/msg/Transition"
        assert r.topics["/mde/transition"].msgcount == 2
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    # the same export again (as after a Ctrl-C that landed as it finished): nothing written, exit 0
    code, text = run_cli(monkeypatch, capsys, "export-bag", str(run), "--out", str(out), "--quiet")
    assert code == 0 and "already holds this export" in text and "nothing written" in text
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    other = tmp_path / "other-run"
    shutil.copytree(run, other)
    code, text = run_cli(monkeypatch, capsys, "export-bag", str(other), "--out", str(out), "--quiet")
    assert code == 2 and "already exists" in text  # another run's export: never overwritten
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before

    mapping = write_text(tmp_path / "m.toml", EXPORTED_MAPPING)
    code, text = import_cli(monkeypatch, capsys, out, mapping, tmp_path / "RUN2")
    assert code == 0, text
    # the re-imported bag holds the run's episode: augment takes the recording once
    from pipeline.augment.runs import load_runs
    from pipeline.augment.source import DatasetError

    with pytest.raises(DatasetError, match="was imported from a recording of .*episode_000000.mcap"):
        load_runs([run, tmp_path / "RUN2"])
    a = read_episode(run / "episodes/episode_000000.mcap").transitions
    b = read_episode(tmp_path / "RUN2/episodes/episode_000000.mcap").transitions
    assert [t.skill for t in a] == [t.skill for t in b]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(y.params, x.params, atol=1e-12)
        np.testing.assert_allclose(y.state_before, x.state_before, atol=1e-9)
        np.testing.assert_allclose(y.state_after, x.state_after, atol=1e-9)
        assert (y.t_start, y.t_end) == pytest.approx((x.t_start, x.t_end), abs=1e-6)


def test_a_damaged_export_record_is_refused_by_import_and_by_the_exporter(box_run, tmp_path, monkeypatch, capsys):
    """The record is what keeps a re-imported export's episodes from being used twice: a damaged one
    is one line naming metadata.yaml, never read as "no record"."""
    from test_door import one_line_exit_2

    run, _ = box_run
    out = tmp_path / "exported"
    code, text = run_cli(monkeypatch, capsys, "export-bag", str(run), "--out", str(out), "--quiet")
    assert code == 0, text
    meta = out / "metadata.yaml"
    good = meta.read_text()
    sha = read_manifest(run)[0][0]["sha256"]
    assert good.count(sha) == 1
    mapping = write_text(tmp_path / "m.toml", EXPORTED_MAPPING)
    for damaged, words in ((good.replace(sha, "zz"), "field 'episodes.0.sha256'"),
                           (good.replace('"schema_version": 1', '"schema_version": 7'), "schema version")):
        meta.write_text(damaged)
        code, text = import_cli(monkeypatch, capsys, out, mapping, tmp_path / "RUN2")
        one_line_exit_2(code, text, "metadata.yaml", words, "export the run again")
        code, text = run_cli(monkeypatch, capsys, "export-bag", str(run), "--out", str(out), "--quiet")
        one_line_exit_2(code, text, "metadata.yaml", words)
    assert not (tmp_path / "RUN2").exists()


def test_export_of_a_written_run(tmp_path):
    """A run built directly with write_episode (two episodes) exports end to end in time."""
    from pipeline.bags.exporter import ExportRequest, export_run

    run = tmp_path / "RUN"
    (run / "episodes").mkdir(parents=True)
    lines = []
    for i in range(2):
        s = State.from_parts([0.4, 0, 0.25, 0], [0.5, 0.1, 0.0115, 0], [0.3, 0.15, 0.0115, 0], 0.07).vec
        frames = [Frame(k * 0.04, {"rod0": ((0.5, 0.1, 0.0115), (0, 0, 0, 1))}, FINGERS, (0.035, 0.035)) for k in range(26)]
        tr = Transition(0, "pick", np.array([0.5, 0.1, 0.0115, 0.0]), s, s, True, 1.0, 0.0, 1.0,
                        [ModelPrediction("simulator", s, 0.0, 0.1)])
        f = f"episodes/episode_{i:06d}.mcap"
        sha = write_episode(run / f, metadata={"task": "rod-in-box", "seed": i}, frames=frames, transitions=[tr],
                            plan=PlanRecord("ours", True, [], {}))
        lines.append(json.dumps({"episode": i, "file": f, "task": "rod-in-box", "seed": i, "planner": "ours",
                                 "n_transitions": 1, "plan_found": True, "goal_reached": False, "sha256": sha}))
    (run / "manifest.jsonl").write_text("\n".join(lines) + "\n")
    s = export_run(ExportRequest(run, tmp_path / "bag"))
    assert [e["offset_s"] for e in s.episodes] == pytest.approx([0.0, 2.0])  # 1 s episode + 1 s gap
    assert [(e["episode"], e["sha256"], e["task"]) for e in s.episodes] == [
        (i, json.loads(line)["sha256"], "rod-in-box") for i, line in enumerate(lines)]
    with AnyReader([tmp_path / "bag"]) as r:
        logged = [(c.topic, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()]
    tf_times = [t for topic, t, _ in logged if topic == "/tf"]
    stamps = [m.header.stamp for topic, _, m in logged if topic == "/mde/transition"]
    assert len(tf_times) == 52 and tf_times == sorted(tf_times)
    assert [st.sec + st.nanosec * 1e-9 for st in stamps] == pytest.approx([1.0, 3.0])  # stamps moved with log time
    # every stamp moved by its episode's offset to the nanosecond: the frames' stamps are their log times
    tf_stamps = [tr.header.stamp for topic, _, m in logged if topic == "/tf" for tr in m.transforms]
    assert [st.sec * 10**9 + st.nanosec for st in tf_stamps] == tf_times and tf_times[26] - tf_times[25] == 10**9
    assert all(0 <= st.nanosec < 10**9 for st in tf_stamps)  # a whole second carried into sec
    assert (s.messages, s.duration_s, s.already) == (len(logged), pytest.approx(max(t for _, t, _ in logged) * 1e-9),
                                                     False)
    again = export_run(ExportRequest(run, tmp_path / "bag"))  # the finished export, as a rerun finds it
    assert (again.already, again.messages, again.episodes) == (True, s.messages, s.episodes)
    assert again.duration_s == pytest.approx(s.duration_s)
    (run / "manifest.jsonl").unlink()  # a bare folder of episode files: their digests computed here
    bare = export_run(ExportRequest(run, tmp_path / "bare"))
    assert [e["sha256"] for e in bare.episodes] == [e["sha256"] for e in s.episodes]


# --------------------------------------------------------------------------- bad input


@pytest.fixture
def box_bag(tmp_path) -> Path:
    keys, skills = box_keyframes()
    return write_ros1(tmp_path / "robot.bag", box_messages(keys, skills, Msgs(get_typestore(Stores.ROS1_NOETIC), True)))


def test_missing_topic_is_a_user_error(box_bag, tmp_path, monkeypatch, capsys):
    mapping = write_text(tmp_path / "m.toml", BOX_MAPPING.replace('rod1 = "/mocap/rod1"', 'rod1 = "/mocap/rod9"'))
    code, out = import_cli(monkeypatch, capsys, box_bag, mapping, tmp_path / "RUN")
    assert code == 2
    assert "/mocap/rod9" in out and "not in the bag" in out and "Traceback" not in out
    assert "(its topics: /franka/ee_pose, /gripper/width, /mocap/rod0, /mocap/rod1, /skill_events)" in out
    assert_nothing_written(tmp_path / "RUN")


@pytest.mark.parametrize("fmt", ["ros1", "rosbag2-mcap"])
@pytest.mark.parametrize("share", [0.02, 0.5, 0.99])
def test_a_recording_cut_short_names_the_tool_that_rebuilds_it(tmp_path, monkeypatch, capsys, fmt, share):
    keys, skills = box_keyframes()
    if fmt == "ros1":
        bag = write_ros1(tmp_path / "robot.bag", box_messages(keys, skills, Msgs(get_typestore(Stores.ROS1_NOETIC), True)))
        data, tool = bag, "(rosbag reindex FILE.bag)"
    else:
        bag = write_ros2(tmp_path / "robot", box_messages(keys, skills, Msgs(get_typestore(Stores.ROS2_HUMBLE), False)),
                         storage=StoragePlugin.MCAP)
        data, tool = next(bag.glob("*.mcap")), "(mcap recover FILE.mcap -o FIXED.mcap, or ros2 bag reindex for a rosbag2 folder)"
    os.truncate(data, int(data.stat().st_size * share))  # the recorder stopped before it closed the file
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN")
    assert code == 2 and out.count("\n") == 1 and "Traceback" not in out
    assert out.startswith(f"error: {bag}: the recording is cut short or its index is damaged, as when a recorder is "
                          "stopped before it closes the file (")
    assert out.endswith(f"); rebuild it {tool} and import the result\n")
    assert_nothing_written(tmp_path / "RUN")


def _ros2_box_bag(folder: Path, storage=StoragePlugin.SQLITE3) -> Path:
    keys, skills = box_keyframes()
    return write_ros2(folder, box_messages(keys, skills, Msgs(get_typestore(Stores.ROS2_HUMBLE), False)), storage=storage)


@pytest.mark.parametrize("damage", ["cut in half", "a page overwritten", "emptied"])
def test_a_damaged_rosbag2_database_is_named_with_how_to_recover_it(tmp_path, monkeypatch, capsys, damage):
    bag = _ros2_box_bag(tmp_path / "robot")
    db = next(bag.glob("*.db3"))
    if damage == "cut in half":
        os.truncate(db, db.stat().st_size // 2)
    elif damage == "a page overwritten":
        data = bytearray(db.read_bytes())
        data[4096:8192] = b"\xff" * 4096
        db.write_bytes(bytes(data))
    else:
        os.truncate(db, 0)
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN")
    assert code == 2 and out.count("\n") == 1 and "Traceback" not in out
    assert out.startswith(f"error: {bag}: the rosbag2 database is damaged or empty (AnyReaderError: Cannot open database")
    assert out.endswith("; recover what it holds (sqlite3's .recover into a new folder, then ros2 bag reindex on that "
                        "folder) and import the result\n")
    assert_nothing_written(tmp_path / "RUN")


def test_a_rosbag2_folder_missing_its_database_is_unreadable_not_damaged(tmp_path, monkeypatch, capsys):
    bag = _ros2_box_bag(tmp_path / "robot")
    db = next(bag.glob("*.db3"))
    db.unlink()  # metadata.yaml names a file that is not there
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN")
    assert (code, out) == (2, f"error: {bag}: cannot read it as a ROS 1 bag, rosbag2 folder or ROS 2 MCAP "
                              f"(AnyReaderError: Some database files are missing: ['{db}'])\n")


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP], ids=["sqlite3", "mcap"])
def test_a_rosbag2_folder_its_recorder_never_closed_names_ros2_bag_reindex(tmp_path, monkeypatch, capsys, storage):
    bag = _ros2_box_bag(tmp_path / "robot", storage)
    (bag / "metadata.yaml").unlink()  # rosbag2 writes it when the recording closes
    name = next(p.name for p in bag.iterdir())
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN")
    assert code == 2 and "Traceback" not in out
    assert out == (f"error: {bag}: a rosbag2 folder without metadata.yaml ({name}), as a recorder stopped before it "
                   f"closes the bag leaves it; rebuild it (ros2 bag reindex {bag}; a cut .mcap first needs mcap "
                   "recover) and import the result\n")
    for p in bag.iterdir():
        p.unlink()  # a folder of nothing a recorder writes
    (bag / "notes.txt").write_text("x")
    code, out = import_cli(monkeypatch, capsys, bag, tmp_path / "m.toml", tmp_path / "RUN")
    assert (code, out) == (2, f"error: {bag}: not a recording (a folder without metadata.yaml or .db3/.mcap files); "
                              "give a rosbag2 folder\n")
    assert_nothing_written(tmp_path / "RUN")


def test_topic_of_the_wrong_type_is_a_user_error(box_bag, tmp_path, monkeypatch, capsys):
    mapping = write_text(tmp_path / "m.toml", BOX_MAPPING.replace('rod1 = "/mocap/rod1"', 'rod1 = "/gripper/width"'))
    code, out = import_cli(monkeypatch, capsys, box_bag, mapping, tmp_path / "RUN")
    assert code == 2
    assert "/gripper/width" in out and "std_msgs/msg/Float64" in out and "PoseStamped" in out
    assert_nothing_written(tmp_path / "RUN")


def test_skill_start_without_end_is_a_user_error(tmp_path, monkeypatch, capsys):
    keys, skills = box_keyframes()
    bag = write_ros1(tmp_path / "cut.bag", box_messages(keys, skills, Msgs(get_typestore(Stores.ROS1_NOETIC), True),
                                                        drop_last_end=True))
    mapping = write_text(tmp_path / "m.toml", BOX_MAPPING)
    code, out = import_cli(monkeypatch, capsys, bag, mapping, tmp_path / "RUN")
    assert code == 2
    assert "/skill_events" in out and "lift-and-drop" in out and "no end event" in out
    assert_nothing_written(tmp_path / "RUN")


@pytest.mark.parametrize("skill, params, words", [
    ("pick", [0.5, 0.12], ("pick at t=1.000 s", "pick takes 4 parameters")),
    # the event's schema (SkillEvent): a number is finite, one written as a string is no number, a skill is a name
    ("pick", [0.5, 0.12, float("nan"), 0.0], ("skill event at t=1.000 s", "field 'params.2'", "finite number")),
    ("pick", ["0.5", "0.12", "0.0115", "0.0"], ("skill event at t=1.000 s", "field 'params.0'",
                                                "valid number (got '0.5')")),
    (3, [0.5, 0.12, 0.0115, 0.0], ("skill event at t=1.000 s", "field 'skill'", "valid string (got 3)")),
])
def test_a_skill_event_its_schema_refuses_is_one_line_naming_topic_and_field(tmp_path, monkeypatch, capsys,
                                                                             skill, params, words):
    keys, skills = box_keyframes()
    skills = [(skill, params, *skills[0][2:]), *skills[1:]]
    bag = write_ros1(tmp_path / "bad.bag", box_messages(keys, skills, Msgs(get_typestore(Stores.ROS1_NOETIC), True)))
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN")
    assert code == 2 and out.strip().count("\n") == 0, out
    assert "/skill_events" in out, out
    for w in words:
        assert w in out, (w, out)
    assert_nothing_written(tmp_path / "RUN")


def test_second_bad_bag_leaves_no_run(box_bag, tmp_path, monkeypatch, capsys):
    """A good bag then a bad one: nothing at all is written (the import is all or nothing)."""
    (tmp_path / "broken.bag").write_bytes(b"not a bag at all")
    mapping = write_text(tmp_path / "m.toml", BOX_MAPPING)
    code, out = run_cli(monkeypatch, capsys, "import-bag", str(box_bag), str(tmp_path / "broken.bag"),
                        "--mapping", str(mapping), "--out", str(tmp_path / "RUN"), "--quiet")
    assert code == 2 and "broken.bag" in out
    assert_nothing_written(tmp_path / "RUN")


def test_stale_pose_is_a_user_error(tmp_path, monkeypatch, capsys):
    keys, skills = box_keyframes()
    msgs = [m for m in box_messages(keys, skills, Msgs(get_typestore(Stores.ROS1_NOETIC), True))
            if not (m[0] == "/mocap/rod1" and m[2] > 0)]  # rod1 seen once, at t=0
    bag = write_ros1(tmp_path / "sparse.bag", msgs)
    mapping = write_text(tmp_path / "m.toml", BOX_MAPPING)
    code, out = import_cli(monkeypatch, capsys, bag, mapping, tmp_path / "RUN")
    assert code == 2 and "topic /mocap/rod1: its latest message" in out and "max_pose_age_s" in out
    assert_nothing_written(tmp_path / "RUN")


def test_a_gripper_joint_the_joint_states_lack_is_named(tmp_path, monkeypatch, capsys):
    keys, skills = drawer_keyframes()
    msgs = [m for m in drawer_messages(keys, skills, Msgs(get_typestore(Stores.ROS2_HUMBLE), False))
            if not (m[0] == "/franka/joint_states" and m[2] < 500_000_000)]  # the joints speak from t = 0.52 s on
    bag = write_ros2(tmp_path / "robot_bag", msgs)
    mapping = write_text(tmp_path / "m.toml", DRAWER_MAPPING.replace('"panda_finger_joint2"', '"left_finger"'))
    code, out = import_cli(monkeypatch, capsys, bag, mapping, tmp_path / "RUN")
    assert code == 2 and out.strip().count("\n") == 0, out
    assert ("topic /franka/joint_states (gripper) message at t=0.520 s lacks the position of joint left_finger "
            f"(it has {', '.join(JOINT_NAMES)}); set topics.gripper.joints") in out, out
    assert_nothing_written(tmp_path / "RUN")


def test_a_skill_event_that_is_no_json_object_is_quoted_cut_short(tmp_path, monkeypatch, capsys):
    keys, skills = box_keyframes()
    msgs = Msgs(get_typestore(Stores.ROS1_NOETIC), True)
    noise = "x" * 100
    bag = write_ros1(tmp_path / "noisy.bag", [*box_messages(keys, skills, msgs),
                                               ("/skill_events", "std_msgs/msg/String", 500_000_000, msgs.string(noise))])
    code, out = import_cli(monkeypatch, capsys, bag, write_text(tmp_path / "m.toml", BOX_MAPPING), tmp_path / "RUN")
    assert code == 2, out
    assert f"topic /skill_events: message {'x' * 60!r} is not a skill event" in out, out
    assert_nothing_written(tmp_path / "RUN")


def test_inline_skills_and_mapping_checks():
    base = {"task": "rod-in-box", "topics": {"ee": "/a", "rod0": "/b", "rod1": "/c", "gripper": "/w"}}
    m = mapping_from_dict({**base, "skills": [{"skill": "pick", "params": [0.5, 0.1, 0.01, 0.0],
                                              "t_start": 1.0, "t_end": 2.0}]})
    assert m.skills[0].skill == "pick" and m.skills_topic is None
    with pytest.raises(MappingError, match="field 'topics.rod2': unknown key"):
        mapping_from_dict({**base, "topics": {**base["topics"], "rod2": "/x"}, "skills": {"topic": "/s"}})
    with pytest.raises(MappingError, match="topics.drawer is required"):
        mapping_from_dict({**base, "task": "rod-in-drawer", "skills": {"topic": "/s"}})
    with pytest.raises(MappingError, match="exactly one"):
        mapping_from_dict(base)
    with pytest.raises(UserError, match="4 parameters"):
        mapping_from_dict({**base, "skills": [{"skill": "pick", "params": [1.0], "t_start": 0, "t_end": 1}]})
    pick = {"skill": "pick", "params": [0.5, 0.1, 0.01, 0.0]}
    drop = {"skill": "lift-and-drop", "params": [0.4, -0.1, 0.18, 0.0]}
    back_to_back = mapping_from_dict({**base, "skills": [{**pick, "t_start": 0, "t_end": 2},
                                                         {**drop, "t_start": 2, "t_end": 3}]})
    assert [s.t_start for s in back_to_back.skills] == [0, 2]  # one may start as the one before ends
    with pytest.raises(MappingError, match=r"pick: needs 0 <= t_start < t_end, got t_start=2.0, t_end=2.0"):
        mapping_from_dict({**base, "skills": [{**pick, "t_start": 2, "t_end": 2}]})  # a skill takes time
    with pytest.raises(UserError, match=r"lift-and-drop starts at t=1.000 s before pick ends \(t=2.000 s\)"):
        mapping_from_dict({**base, "skills": [{**pick, "t_start": 0, "t_end": 2}, {**drop, "t_start": 1, "t_end": 3}]})
    with pytest.raises(UserError, match="must not overlap"):
        mapping_from_dict({**base, "skills": [
            {"skill": "pick", "params": [0.5, 0.1, 0.01, 0.0], "t_start": 0, "t_end": 2},
            {"skill": "lift-and-drop", "params": [0.4, -0.1, 0.18, 0.0], "t_start": 1, "t_end": 3}]})


def test_skill_spans_pair_events_by_hand_on_a_recording_that_starts_late():
    from types import SimpleNamespace

    from pipeline.bags.reader import STRING, BagData, BagError, RawEvent
    from pipeline.bags.series import GripperSeries
    from pipeline.bags.spans import skill_spans

    origin = 7_000_000_000  # the recording's first message, 7 s after the epoch
    base = {"task": "rod-in-box", "topics": {"ee": "/a", "rod0": "/b", "rod1": "/c", "gripper": "/w"},
            "skills": {"topic": "/s"}}
    mapping = mapping_from_dict(base)
    pick, drop = [0.5, 0.1, 0.01, 0.0], [0.4, -0.1, 0.18, 0.0]

    def spans(events: list[tuple[float, object]], msgtype: str = STRING):
        data = BagData(Path("r.bag"), "mcap", origin, {}, GripperSeries("/w", np.zeros(0, np.int64), np.zeros(0)),
                       [RawEvent(origin + round(t * 1e9), p, msgtype) for t, p in events], "/s")
        return [(s.skill, list(s.params), s.t_start, s.t_end) for s in skill_spans(data, mapping)]

    def event(**fields) -> str:
        return json.dumps(fields)

    # given out of order; an end may name its skill or not, and the params may come with either event
    assert spans([(3.0, event(event="start", skill="lift-and-drop")),
                  (1.0, event(event="start", skill="pick", params=pick)),
                  (4.5, event(event="end", params=drop)), (2.0, event(event="end", skill="pick"))]) == [
        ("pick", pick, pytest.approx(1.0), pytest.approx(2.0)),
        ("lift-and-drop", drop, pytest.approx(3.0), pytest.approx(4.5))]
    # the skill may be named on the end event alone
    assert spans([(1.0, event(event="start", params=pick)), (2.0, event(event="end", skill="pick"))])[0][0] == "pick"
    with pytest.raises(BagError, match=r"end of lift-and-drop at t=2.000 s, but pick started at t=1.000 s"):
        spans([(1.0, event(event="start", skill="pick", params=pick)),
               (2.0, event(event="end", skill="lift-and-drop"))])
    with pytest.raises(BagError, match=r"pick at t=1.000 s has no params list"):
        spans([(1.0, event(event="start", skill="pick")), (2.0, event(event="end"))])
    # this project's own transition messages, stamped at the skill's end with its start and end times
    done = SimpleNamespace(skill="pick", params=pick, t_start=10.0, t_end=10.25)
    assert spans([(2.0, done)], msgtype="mde_msgs/msg/Transition") == [
        ("pick", pick, pytest.approx(1.75), pytest.approx(2.0))]
    # stamped to the nanosecond, the duration not: a skill from the origin, or from the end of the one
    # before, starts there, not a fraction of a nanosecond before it
    def transitions(*times: tuple[str, list, float, float]):
        return spans([(t1, SimpleNamespace(skill=k, params=p, t_start=t0, t_end=t1)) for k, p, t0, t1 in times],
                     msgtype="mde_msgs/msg/Transition")

    at_origin = transitions(("pick", pick, 0.0, 0.1234567891))  # stamped at 123456789 ns
    assert at_origin[0][2:] == (0.0, 123456789 * 1e-9)
    end = 0.1234567896  # stamped at 123456790 ns, the next skill's start 0.4 ns before that
    back_to_back = transitions(("pick", pick, 0.0, end), ("lift-and-drop", drop, end, 0.5))
    assert back_to_back[1][2] == back_to_back[0][3] == 123456790 * 1e-9
    with pytest.raises(BagError, match=r"lift-and-drop starts at t=0.123 s before pick ends"):  # a real overlap
        transitions(("pick", pick, 0.0, end), ("lift-and-drop", drop, end - 2e-9, 0.5))


def test_frames_start_when_every_topic_has_spoken_and_keep_only_grid_points_with_news():
    from pipeline.bags.reader import BagData
    from pipeline.bags.series import GripperSeries, PoseSeries
    from pipeline.bags.states import frames

    ms = 1_000_000
    q = (0.0, 0.0, 0.0, 1.0)

    def poses(*t_ms):
        return PoseSeries.from_samples("/p", [(t * ms, (t / 1000, 0.0, 0.0), q) for t in t_ms])

    def data(ee, rod0, rod1, grip):
        gripper = GripperSeries.from_samples("/w", [(t * ms, 0.01, ("f1", "f2"), (t / 1000, t / 1000)) for t in grip])
        topics = {"ee": poses(*ee), "rod0": poses(*rod0), "rod1": poses(*rod1)}
        return BagData(Path("r.bag"), "mcap", 0, topics, gripper)

    # every topic has a sample from 40 ms on (rod1's first); at 20 Hz the points 40, 90, ..., 340 ms see
    # ee's samples at 50, 100, 150 ms, the gripper's at 120 ms and rod0's second at 300 ms (the point past
    # the last sample shows it); 240 and 290 ms bring nothing new and are left out
    got = frames(data(ee=(0, 50, 100, 150), rod0=(20, 300), rod1=(40,), grip=(10, 120)), 20.0)
    assert [round(f.t, 6) for f in got] == [0.04, 0.09, 0.14, 0.19, 0.34]
    assert [(f.poses["ee"][0][0], f.poses["rod0"][0][0], f.joint_positions[0]) for f in got] == [
        (0.0, 0.02, 0.01), (0.05, 0.02, 0.01), (0.1, 0.02, 0.12), (0.15, 0.02, 0.12), (0.15, 0.3, 0.12)]
    assert got[0].joint_names == ("f1", "f2") and got[0].poses["rod1"] == ((0.04, 0.0, 0.0), q)
    once = frames(data(ee=(500,), rod0=(500,), rod1=(500,), grip=(500,)), 20.0)  # one sample each, at once
    assert [f.t for f in once] == [0.5]


def test_the_state_at_a_time_is_each_topics_latest_pose_and_a_pose_older_than_allowed_is_refused():
    from pipeline.bags.reader import BagData, BagError
    from pipeline.bags.series import GripperSeries, PoseSeries
    from pipeline.bags.states import state_at

    ms = 1_000_000
    mapping = mapping_from_dict({"task": "rod-in-drawer", "max_pose_age_s": 0.5, "skills": {"topic": "/s"},
                                 "topics": {"ee": "/a", "rod0": "/b", "rod1": "/c", "gripper": "/w", "drawer": "/d"}})

    def series(label: str, yaw: float, *t_ms, quat=rod_quat):
        return PoseSeries.from_samples(label, [(t * ms, (0.4, 0.1 * i, 0.02), quat(yaw)) for i, t in enumerate(t_ms)])

    gripper = GripperSeries.from_samples("/w", [(150 * ms, 0.03, ("f",), (0.015,)), (900 * ms, 0.05, ("f",), (0.025,))])
    topics = {"ee": series("/a", 2.5, 0, 600, quat=ee_quat), "rod0": series("/b", 2.5, 100),
              "rod1": series("/c", -0.4, 200), "drawer": series("/d", 0.3, 300)}
    data = BagData(Path("r.bag"), "mcap", 0, topics, gripper)
    s = state_at(data, mapping, 600 * ms, "the pick start").vec  # rod0's pose is 0.5 s old: just not stale
    # the hand's heading as it is; a rod's folded by a half turn; the drawer's position alone; the latest
    # gripper width at or before the time
    np.testing.assert_allclose(s, [0.4, 0.1, 0.02, 2.5, 0.4, 0.0, 0.02, 2.5 - math.pi, 0.4, 0.0, 0.02, -0.4, 0.03,
                                   0.4, 0.0, 0.02], atol=1e-9)
    with pytest.raises(BagError, match=r"r.bag: topic /b: its latest message before the pick end \(t=0.601 s\) is "
                                       r"0.501 s old, more than max_pose_age_s=0.5"):
        state_at(data, mapping, 601 * ms, "the pick end")
    with pytest.raises(BagError, match=r"topic /b has no message at or before the start \(t=0.050 s; its first is at "
                                       r"t=0.100 s\)"):
        state_at(data, mapping, 50 * ms, "the start")


@pytest.mark.parametrize("change, words", [
    ({"max_pose_age_s": True}, "'max_pose_age_s': Input should be a valid number"),  # a TOML boolean is no number
    ({"params": [True, 0.1, 0.01, 0.0]}, r"'skills.entries.0.params.0': Input should be a valid number"),
    ({"params": [0.5, 0.1, float("nan"), 0.0]}, r"'skills.entries.0.params.2': Input should be a finite number"),
    ({"t_start": False}, r"'skills.entries.0.t_start': Input should be a valid number"),
    ({"t_end": "2.0"}, r"'skills.entries.0.t_end': Input should be a valid number"),
    ({"skill": 3}, r"'skills.entries.0.skill': Input should be a valid string"),
    ({"extra": 1}, r"'skills.entries.0.extra': unknown key"),
    ({"t_start": 3.0}, r"'skills.entries.0': pick: needs 0 <= t_start < t_end"),
    ({"topics": {"ee": 3}}, r"'topics.ee': must be a topic name or a table \{topic, child_frame\} \(got 3\)"),
    ({"topics": {"ee": " "}}, r"'topics.ee.topic': must be a topic name, not empty or blank"),
    ({"topics": {"gripper": {"topic": "/w", "joints": []}}}, r"'topics.gripper.joints': Tuple should have at least 1"),
    ({"topics": {"ee": {"topic": "/tf", "child_frame": ""}}}, r"'topics.ee.child_frame': String should have at least 1"),
    ({"time": "wall"}, r"'time': unknown time source; expected one of log, header"),
    ({"frame_rate_hz": 5}, r"'frame_rate_hz': Input should be greater than or equal to 20"),
])
def test_a_mapping_value_of_the_wrong_kind_is_refused(change, words):
    span = {"skill": "pick", "params": [0.5, 0.1, 0.01, 0.0], "t_start": 1.0, "t_end": 2.0}
    topics = {"ee": "/a", "rod0": "/b", "rod1": "/c", "gripper": "/w", **change.get("topics", {})}
    top = {k: v for k, v in change.items() if k in ("max_pose_age_s", "time", "frame_rate_hz")}
    span.update({k: v for k, v in change.items() if k not in top and k != "topics"})
    with pytest.raises(MappingError, match=words) as e:
        mapping_from_dict({"task": "rod-in-box", "topics": topics, **top, "skills": [span]}, "m.toml")
    assert str(e.value).startswith("m.toml: field ") and "\n" not in str(e.value)


def test_console_script_exit_code(tmp_path):
    """The installed `pipe` script: a missing mapping file is one line on stderr and exit code 2."""
    pipe = Path(sys.executable).with_name("pipe")
    bag = tmp_path / "x.bag"
    bag.write_bytes(b"")
    r = subprocess.run([str(pipe), "import-bag", str(bag), "--mapping", str(tmp_path / "nope.toml"),
                        "--out", str(tmp_path / "RUN")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "nope.toml" in r.stderr
    assert not (tmp_path / "RUN").exists()


def test_augment_refuses_a_run_beside_an_import_of_its_own_episode_file(box_run, tmp_path, monkeypatch, capsys):
    # the same recording twice would sit in train and test alike
    from pipeline.augment.runs import load_runs
    from pipeline.augment.source import DatasetError

    run, _ = box_run
    mapping = write_text(tmp_path / "m.toml", EXPORTED_MAPPING)
    code, text = import_cli(monkeypatch, capsys, run / "episodes/episode_000000.mcap", mapping, tmp_path / "AGAIN")
    assert code == 0, text
    with pytest.raises(DatasetError, match="was imported from a recording of .*episode_000000.mcap, which is given too"):
        load_runs([run, tmp_path / "AGAIN"])
    assert len(load_runs([tmp_path / "AGAIN"])) == 1
