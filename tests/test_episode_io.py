"""Episode MCAP files: round trip, ROS 2 tool compatibility, damage handling, doctor, salvage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from pipeline.runs import format as episode_format
from pipeline.runs.checker import check_episode
from pipeline.runs.reader import read_episode, read_episode_metadata, read_frames
from pipeline.runs.salvage import salvage_episode
from pipeline.runs.writer import write_episode
from planner.digest import sha256_file
from pipeline.runs.format import TF_MIN_RATE_HZ, EpisodeFileError
from planner.constants import SCHEMA_VERSION
from planner.records import Frame, ModelPrediction, PlanRecord, PlanStep, Transition
from planner.state import STATE_DIM, layout

N_FRAMES = 400  # large enough that a 60% cut leaves whole 32 KiB chunks
FRAME_DT = 0.02  # 50 Hz
POSE_NAMES = ("ee", "rod0", "rod1", *(f"panda_link{i}" for i in range(8)))
JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8)) + ("panda_finger_joint1", "panda_finger_joint2")
MODELS = ("simulator", "analytical-pick-place", "analytical-drawer")


def make_frames(n: int, dt: float, rng: np.random.Generator) -> list[Frame]:
    frames = []
    for i in range(n):
        poses = {}
        for name in POSE_NAMES:
            q = rng.normal(size=4)
            poses[name] = (tuple(rng.uniform(-1, 1, 3)), tuple(q / np.linalg.norm(q)))
        frames.append(
            Frame(
                t=i * dt,
                poses=poses,
                joint_names=JOINTS,
                joint_positions=tuple(rng.uniform(-2, 2, len(JOINTS))),
                joint_velocities=tuple(rng.uniform(-1, 1, len(JOINTS))),
            )
        )
    return frames


def make_transition(
    index: int, t_start: float, t_end: float, rng: np.random.Generator, truth: bool
) -> Transition:
    before, after = rng.normal(size=STATE_DIM), rng.normal(size=STATE_DIM)
    return Transition(
        index=index,
        skill=("pick", "lift-and-drop")[index % 2],
        params=rng.normal(size=4),
        state_before=before,
        state_after=after,
        terminated=index == 0,
        exec_time_s=t_end - t_start,
        t_start=t_start,
        t_end=t_end,
        predictions=[
            ModelPrediction(
                model=m,
                predicted=rng.normal(size=STATE_DIM),
                deviation=float(rng.uniform(0, 0.1)),
                compute_time_s=float(rng.uniform(0, 2)),
            )
            for m in MODELS[: 2 + index % 2]
        ],
        true_before=before + 0.001 if truth else None,
        true_after=after - 0.001 if truth else None,
    )


def make_episode(seed: int = 0, n_frames: int = N_FRAMES, dt: float = FRAME_DT) -> dict:
    rng = np.random.default_rng(seed)
    t_mid, t_last = (n_frames // 2) * dt, (n_frames - 1) * dt
    transitions = [make_transition(0, 0.0, t_mid, rng, True), make_transition(1, t_mid, t_last, rng, False)]
    plan = PlanRecord(
        method="ours",
        plan_found=True,
        steps=[
            PlanStep(skill=t.skill, params=t.params, model=MODELS[i], predicted=t.state_after)
            for i, t in enumerate(transitions)
        ],
        stats={"expansions": 42, "planning_time_s": 1.5, "model_evals": {"simulator": 3}},
    )
    metadata = {
        "task": "rod-in-box",
        "seed": seed,
        "planner": "ours",
        "world_profile": {"rod_mass": [0.05, 0.051], "friction": 0.9},
        "package_version": "0.1.0",
        "note": "123",  # a string that looks like JSON must come back as a string
    }
    return {
        "metadata": metadata,
        "frames": make_frames(n_frames, dt, rng),
        "transitions": transitions,
        "plan": plan,
    }


@pytest.fixture(scope="module")
def episode() -> dict:
    return make_episode()


@pytest.fixture(scope="module")
def good_file(tmp_path_factory: pytest.TempPathFactory, episode: dict) -> Path:
    path = tmp_path_factory.mktemp("good") / "episode_000000.mcap"
    write_episode(path, **episode)
    return path


def _cut(src: Path, dst: Path, keep: int) -> Path:
    dst.write_bytes(src.read_bytes()[:keep])
    return dst


def assert_exact(x, y, name: str) -> None:
    """Bit-equal float64 values (a float32 round trip would lose digits)."""
    x, y = np.asarray(x), np.asarray(y)
    assert x.dtype == np.float64, (name, x.dtype)
    assert x.shape == y.shape and np.array_equal(x, y), name


def assert_transitions_equal(a: Transition, b: Transition) -> None:
    assert (a.index, a.skill, a.terminated) == (b.index, b.skill, b.terminated)
    assert a.exec_time_s == b.exec_time_s
    # start and end are message stamps: whole nanoseconds
    assert abs(a.t_start - b.t_start) < 1e-9 and abs(a.t_end - b.t_end) < 1e-9
    for name in ("params", "state_before", "state_after"):
        assert_exact(getattr(a, name), getattr(b, name), name)
    for name in ("true_before", "true_after"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert_exact(x, y, name)
    assert [p.model for p in a.predictions] == [p.model for p in b.predictions]
    for p, q in zip(a.predictions, b.predictions, strict=True):
        assert_exact(p.predicted, q.predicted, "predicted")
        assert (p.deviation, p.compute_time_s) == (q.deviation, q.compute_time_s)


def assert_frames_equal(a: list[Frame], b: list[Frame]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert abs(x.t - y.t) < 1e-9 and x.joint_names == y.joint_names
        assert_exact(x.joint_positions, y.joint_positions, "joint_positions")
        assert_exact(x.joint_velocities, y.joint_velocities, "joint_velocities")
        assert x.poses.keys() == y.poses.keys()
        for name in x.poses:
            assert_exact(x.poses[name][0], y.poses[name][0], name)
            assert_exact(x.poses[name][1], y.poses[name][1], name)


# --------------------------------------------------------------------------- round trip


def test_round_trip(good_file: Path, episode: dict) -> None:
    ep = read_episode(good_file)
    assert ep.n_frames == N_FRAMES
    assert len(ep.transitions) == len(episode["transitions"])
    for a, b in zip(ep.transitions, episode["transitions"], strict=True):
        assert_transitions_equal(a, b)
    plan = episode["plan"]
    assert (ep.plan.method, ep.plan.plan_found, ep.plan.stats) == (plan.method, plan.plan_found, plan.stats)
    for s, t in zip(ep.plan.steps, plan.steps, strict=True):
        assert (s.skill, s.model) == (t.skill, t.model)
        assert_exact(s.params, t.params, "params")
        assert_exact(s.predicted, t.predicted, "predicted")


def test_metadata(good_file: Path, episode: dict) -> None:
    md = read_episode_metadata(good_file)
    for key, value in episode["metadata"].items():
        assert md[key] == value, key
    assert md["note"] == "123"
    assert md["schema_version"] == SCHEMA_VERSION
    assert md["state_layout"] == layout()
    assert md["n_transitions"] == 2 and md["n_frames"] == N_FRAMES


@pytest.mark.parametrize("key, value", [
    ("goal_reached", "false"),  # a string would count as reached
    ("task", "rod-in-space"),
    ("seed", -2),
    ("planner", ""),
])
def test_metadata_that_breaks_its_schema_is_refused_by_every_reader_and_reported_by_doctor(
        tmp_path: Path, episode: dict, key, value) -> None:
    path = tmp_path / "episode_000001.mcap"
    write_episode(path, **dict(episode, metadata={**episode["metadata"], key: value}))
    for read in (read_episode_metadata, read_episode, read_frames):
        with pytest.raises(EpisodeFileError, match=rf"episode_000001.mcap: field '{key}': .*; run `pipe doctor`"):
            read(path)
    assert [(i.code, i.message.split(":")[0]) for i in check_episode(path) if i.severity == "error"] == [
        ("metadata", f"field '{key}'")]


def test_metadata_whose_json_keys_are_not_a_list_of_names_is_refused(tmp_path: Path, episode: dict) -> None:
    path = tmp_path / "episode_000001.mcap"
    write_episode(path, **episode)
    raw = episode_format.encode_metadata({**episode["metadata"], "schema_version": SCHEMA_VERSION,
                                          "n_frames": 1, "n_transitions": 2})
    for json_keys in ("5", "[[1]]", "{"):
        with pytest.raises(EpisodeFileError, match="`episode` metadata is not valid JSON"):
            episode_format.checked_metadata(path, {**raw, episode_format.JSON_KEYS_FIELD: json_keys})


def test_metadata_text_does_not_depend_on_key_order() -> None:
    """Workers build the same metadata in any order; the file and the fingerprints must not see it."""
    a = {"seed": 3, "planner": {"b": 1, "a": np.float64(0.5)}, "task": "rod-in-box", "path": Path("runs/x")}
    b = {"task": "rod-in-box", "path": Path("runs/x"), "planner": {"a": 0.5, "b": np.int64(1)}, "seed": 3}
    assert episode_format.dumps(a) == episode_format.dumps(b) == (
        '{"path": "runs/x", "planner": {"a": 0.5, "b": 1}, "seed": 3, "task": "rod-in-box"}')
    assert episode_format.encode_metadata(a) == episode_format.encode_metadata(b)
    assert episode_format.encode_metadata(a)[episode_format.JSON_KEYS_FIELD] == '["path", "planner", "seed"]'


def test_messages_are_numbered_per_topic_and_the_data_section_carries_its_crc(good_file: Path) -> None:
    from mcap.records import Channel, DataEnd, Message
    from mcap.stream_reader import StreamReader

    with open(good_file, "rb") as f:
        records = list(StreamReader(f, validate_crcs=True).records)
    topics = {r.id: r.topic for r in records if isinstance(r, Channel)}
    numbers: dict[str, list[int]] = {}
    for r in records:
        if isinstance(r, Message):
            numbers.setdefault(topics[r.channel_id], []).append(r.sequence)
    assert len(numbers) == 4 and all(n == list(range(len(n))) for n in numbers.values()), numbers
    (end,) = [r for r in records if isinstance(r, DataEnd)]
    assert end.data_section_crc != 0


def test_frames_may_share_a_time_but_not_go_back(tmp_path: Path) -> None:
    ep = make_episode(seed=3, n_frames=5)
    ep["frames"][2].t = ep["frames"][1].t  # two samples of one instant
    write_episode(tmp_path / "same.mcap", **ep)
    ep["frames"][2].t = ep["frames"][1].t - 1e-3
    with pytest.raises(ValueError, match="frame times must not decrease"):
        write_episode(tmp_path / "back.mcap", **ep)
    assert not (tmp_path / "back.mcap").exists()


def test_write_returns_sha_and_leaves_no_tmp(tmp_path: Path, episode: dict) -> None:
    path = tmp_path / "episode_000001.mcap"
    digest = write_episode(path, **episode)
    assert digest == sha256_file(path) and len(digest) == 64
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_failed_write_leaves_nothing(tmp_path: Path, episode: dict) -> None:
    bad = dict(episode, frames=list(reversed(episode["frames"][:3])))  # time goes backwards
    with pytest.raises(ValueError):
        write_episode(tmp_path / "e.mcap", **bad)
    assert list(tmp_path.iterdir()) == []


def test_read_frames(tmp_path: Path) -> None:
    ep = make_episode(seed=3, n_frames=5)
    path = tmp_path / "e.mcap"
    write_episode(path, **ep)
    assert_frames_equal(read_frames(path), ep["frames"])


# --------------------------------------------------------------------------- other tools read it


def test_rosbags_anyreader_reads_everything(good_file: Path, episode: dict) -> None:
    counts: dict[str, int] = {}
    with AnyReader([good_file]) as reader:  # uses only the definitions embedded in the file
        for conn, t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/mde/transition":
                tr = episode["transitions"][msg.index]
                assert t_ns == round(tr.t_end * 1e9)
                assert np.allclose(msg.state_after, tr.state_after)
                assert [p.model for p in msg.predictions] == [p.model for p in tr.predictions]
            elif conn.topic == "/tf":
                assert msg.transforms[0].header.frame_id == "world"
                assert [t.child_frame_id for t in msg.transforms] == list(POSE_NAMES)
            elif conn.topic == "/mde/plan":
                assert t_ns == 0 and msg.plan_found
    assert counts == {"/tf": N_FRAMES, "/joint_states": N_FRAMES, "/mde/transition": 2, "/mde/plan": 1}


def test_mcap_reader_profile_encodings_and_chunks(good_file: Path) -> None:
    with open(good_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert len(summary.chunk_indexes) >= 5
        assert {c.compression for c in summary.chunk_indexes} <= {"zstd", "lz4"}
        last: dict[str, int] = {}
        n = 0
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert message.log_time >= last.get(channel.topic, 0)  # monotonic per topic
            last[channel.topic] = message.log_time
            n += decoded is not None
    assert n == summary.statistics.message_count == 2 * N_FRAMES + 3


# --------------------------------------------------------------------------- damaged files


def _wrong_version(path: Path, episode: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    with monkeypatch.context() as m:
        m.setattr(episode_format, "SCHEMA_VERSION", SCHEMA_VERSION + 1)
        write_episode(path, **episode)


DAMAGE = ["truncated-50", "cut-last-10", "zero-byte", "garbage", "magic-then-garbage", "wrong-version"]


@pytest.fixture(params=DAMAGE)
def damaged(
    request: pytest.FixtureRequest,
    tmp_path: Path,
    good_file: Path,
    episode: dict,
    monkeypatch: pytest.MonkeyPatch,
) -> Path:
    path = tmp_path / f"{request.param}.mcap"
    data = good_file.read_bytes()
    rng = np.random.default_rng(1)
    if request.param == "truncated-50":
        path.write_bytes(data[: len(data) // 2])
    elif request.param == "cut-last-10":
        path.write_bytes(data[:-10])
    elif request.param == "zero-byte":
        path.write_bytes(b"")
    elif request.param == "garbage":
        path.write_bytes(rng.bytes(5000))
    elif request.param == "magic-then-garbage":
        path.write_bytes(data[:8] + rng.bytes(5000))
    else:
        _wrong_version(path, episode, monkeypatch)
    return path


def test_damaged_file_raises_episode_file_error(damaged: Path) -> None:
    for read in (read_episode, read_episode_metadata, read_frames):
        with pytest.raises(EpisodeFileError) as info:
            read(damaged)
        message = str(info.value)
        assert str(damaged) in message and "\n" not in message
        if damaged.stem == "wrong-version":
            assert "schema version" in message and "re-record" in message
        if damaged.stem == "zero-byte":
            assert message == f"{damaged}: empty file (0 bytes); delete it and re-record the episode"


# what `pipe doctor` names each damage: its code, and for a truncated file the messages a salvage recovers
DAMAGE_ISSUES = {
    "truncated-50": ("truncated", "; 401 messages are readable: `pipe doctor --repair` salvages them"),
    "cut-last-10": ("truncated", f"; {2 * N_FRAMES + 3} messages are readable"),  # all: only the end is cut
    "zero-byte": ("empty", "zero-byte file"),
    "garbage": ("not-mcap", "bad magic bytes"),
    "magic-then-garbage": ("not-mcap", "no valid MCAP header"),
    "wrong-version": ("schema-version", "schema version"),
}


def test_damaged_file_gives_error_issues(damaged: Path) -> None:
    issues = check_episode(damaged)
    code, words = DAMAGE_ISSUES[damaged.stem]
    assert [(i.severity, i.code) for i in issues] == [("error", code)], issues
    assert words in issues[0].message


def _rewrite(src: Path, dst: Path, *, profile: str = episode_format.PROFILE, drop: tuple[str, ...] = (),
             types: dict[str, str] | None = None, encodings: dict[str, str] | None = None,
             twice: str | None = None, garble: str | None = None, metadata=lambda md: md) -> Path:
    """`src` written again message for message, with one fault: another profile, a topic dropped, a
    topic's type or encoding renamed, a topic's first message written twice or garbled, the episode
    metadata changed (None: left out)."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
        records = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
    with open(dst, "wb") as out:
        writer = McapWriter(out)
        writer.start(profile=profile)
        ids = {}
        for cid, c in summary.channels.items():
            if c.topic not in drop:
                schema = summary.schemas[c.schema_id]
                sid = writer.register_schema((types or {}).get(c.topic, schema.name), schema.encoding, schema.data)
                ids[cid] = writer.register_channel(c.topic, (encodings or {}).get(c.topic, c.message_encoding), sid)
        done = set()
        for _, channel, m in messages:
            if channel.id in ids:
                first = channel.topic not in done
                done.add(channel.topic)
                data = m.data[:4] + b"\xff" * 3 if first and channel.topic == garble else m.data
                for _ in range(2 if first and channel.topic == twice else 1):
                    writer.add_message(ids[channel.id], m.log_time, data, m.publish_time)
        for name, md in records:
            md = metadata(md) if name == episode_format.METADATA_NAME else md
            if md is not None:
                writer.add_metadata(name, md)
        writer.finish()
    return dst


def _no_layout(md: dict) -> dict:
    return {k: v for k, v in md.items() if k != "state_layout"}


F = episode_format
FAULTS = {  # fault -> (rewrite arguments, the issues doctor reports: severity, code, words of the message)
    "as written": ({}, []),
    "another profile": ({"profile": "ros1"}, [("error", "profile", "'ros1', expected 'ros2'")]),
    "no joint states": ({"drop": (F.TOPIC_JOINT_STATES,)},
                        [("error", "missing-topic", f"required topic {F.TOPIC_JOINT_STATES} is absent")]),
    "another tf type": ({"types": {F.TOPIC_TF: "geometry_msgs/msg/TransformStamped"}},
                        [("error", "topic-type", "/tf has type geometry_msgs/msg/TransformStamped"),
                         ("error", "decode", f"{N_FRAMES} messages do not deserialise (first: /tf at 0 ns")]),
    "tf as json": ({"encodings": {F.TOPIC_TF: "json"}},
                   [("error", "encoding", "channel /tf is not a ros2msg schema with cdr messages"),
                    ("error", "decode", f"{N_FRAMES} messages do not deserialise")]),
    "one garbled joint state": ({"garble": F.TOPIC_JOINT_STATES},
                                [("error", "decode", "1 messages do not deserialise (first: /joint_states at 0 ns")]),
    "no metadata": ({"metadata": lambda md: None}, [("error", "no-metadata", "no `episode` metadata record")]),
    "no state layout": ({"metadata": _no_layout},
                        [("warning", "metadata", "metadata has no state_layout")]),
    "two plans": ({"twice": F.TOPIC_PLAN}, [("error", "plan-count", "2 messages on /mde/plan, expected 1")]),
    "no state layout, two plans": (  # a metadata warning does not end the check
        {"metadata": _no_layout, "twice": F.TOPIC_PLAN},
        [("warning", "metadata", "no state_layout"), ("error", "plan-count", "2 messages on /mde/plan")]),
    "a transition twice": ({"twice": F.TOPIC_TRANSITION},
                           [("error", "transition-index", "transition index 0 appears twice"),
                            ("error", "transition-count", "3 transitions, metadata says 2"),
                            ("warning", "transition-index", "not 0, 1, 2")]),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_doctor_names_each_fault_of_a_readable_file(fault: str, tmp_path: Path, good_file: Path) -> None:
    kwargs, want = FAULTS[fault]
    issues = check_episode(_rewrite(good_file, tmp_path / "episode.mcap", **kwargs))
    assert [(i.severity, i.code) for i in issues] == [(s, c) for s, c, _ in want], issues
    for issue, (_, _, words) in zip(issues, want):
        assert words in issue.message, issue


def test_an_episode_without_transitions_is_a_warning(tmp_path: Path) -> None:
    ep = make_episode()
    ep["transitions"] = []
    ep["plan"].steps.clear()
    write_episode(tmp_path / "episode.mcap", **ep)
    issues = check_episode(tmp_path / "episode.mcap")
    assert [(i.severity, i.code) for i in issues] == [("warning", "no-transitions")], issues


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFileError):
        read_episode(tmp_path / "nope.mcap")
    assert [i.code for i in check_episode(tmp_path / "nope.mcap")] == ["missing"]


def test_a_failure_of_the_decompressor_or_of_anything_else_is_named_by_its_kind() -> None:
    import zstandard

    from pipeline.runs.reader import describe_error, error_advice

    class ZstdFrameError(Exception):  # another binding's error, known by its name alone
        pass

    assert describe_error(zstandard.ZstdError("bad frame\nheader")) == "compressed chunk is corrupt (bad frame header)"
    assert describe_error(ZstdFrameError("short")) == "compressed chunk is corrupt (short)"
    assert describe_error(KeyError("x")) == "corrupt, or not an episode of this pipeline (KeyError: 'x')"
    assert error_advice(KeyError("x")) == "re-record the episode"


def test_flipped_byte_is_detected(tmp_path: Path, good_file: Path) -> None:
    data = bytearray(good_file.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a compressed chunk
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(data))
    issues = check_episode(path)
    assert any(i.severity == "error" for i in issues), issues
    for read in (read_episode, read_frames):
        with pytest.raises(EpisodeFileError):
            read(path)


# --------------------------------------------------------------------------- doctor


def test_check_good_file_is_clean(good_file: Path) -> None:
    assert check_episode(good_file) == []


def test_nan_deviation_is_an_error(tmp_path: Path) -> None:
    ep = make_episode(seed=5, n_frames=60)
    ep["transitions"][1].predictions[0].deviation = float("nan")
    path = tmp_path / "nan.mcap"
    write_episode(path, **ep)
    issues = check_episode(path)
    assert [i.code for i in issues if i.severity == "error"] == ["non-finite"]
    assert "deviation" in issues[0].message


def test_low_tf_rate_is_a_warning(tmp_path: Path) -> None:
    path = tmp_path / "slow.mcap"
    write_episode(path, **make_episode(seed=6, n_frames=20, dt=0.1))  # 10 Hz
    issues = check_episode(path)
    assert [(i.severity, i.code) for i in issues] == [("warning", "tf-rate")]


def test_tf_at_exactly_the_contract_rate_passes_and_a_gap_names_its_transition(tmp_path: Path) -> None:
    path = tmp_path / "exact.mcap"
    assert TF_MIN_RATE_HZ == 20.0  # the file contract (DESIGN.md): the numbers below are written for it
    write_episode(path, **make_episode(seed=6, n_frames=40, dt=0.05))  # 20 Hz, the floor
    assert check_episode(path) == []
    write_episode(path, **make_episode(seed=6, n_frames=40, dt=0.0505))  # 19.8 Hz: just below it
    assert [(i.severity, i.code) for i in check_episode(path)] == [("warning", "tf-rate")]
    ep = make_episode(seed=6, n_frames=100, dt=0.02)  # 50 Hz; transition 1 runs from 1.0 s to 1.98 s
    ep["frames"] = [f for f in ep["frames"] if not 1.39 < f.t < 1.69]  # none from 1.38 s to 1.70 s
    write_episode(path, **ep)
    issues = check_episode(path)
    assert [(i.severity, i.code) for i in issues] == [("warning", "tf-rate")], issues
    assert "during transition 1 (lift-and-drop): 0.320 s without a sample (3.1 Hz)" in issues[0].message


# --------------------------------------------------------------------------- salvage


def test_salvage_truncated_file(tmp_path: Path, good_file: Path) -> None:
    cut = _cut(good_file, tmp_path / "cut.mcap", int(good_file.stat().st_size * 0.6))
    out = tmp_path / "salvaged.mcap"
    n = salvage_episode(cut, out)
    assert 0 < n < 2 * N_FRAMES + 3
    assert not (tmp_path / "salvaged.mcap.tmp").exists()
    ep = read_episode(out)  # metadata and plan come first in the file, so they survive
    assert ep.plan.method == "ours" and 0 < ep.n_frames < N_FRAMES
    with AnyReader([out]) as reader:
        assert sum(1 for _ in reader.messages()) == n
    issues = check_episode(out)
    assert not [i for i in issues if i.severity == "error"], issues


def test_salvage_complete_file_keeps_everything(tmp_path: Path, good_file: Path, episode: dict) -> None:
    out = tmp_path / "copy.mcap"
    assert salvage_episode(good_file, out) == 2 * N_FRAMES + 3
    assert check_episode(out) == []
    ep = read_episode(out)
    for key, value in episode["metadata"].items():
        assert ep.metadata[key] == value, key
    assert ep.n_frames == N_FRAMES
    for a, b in zip(ep.transitions, episode["transitions"], strict=True):
        assert_transitions_equal(a, b)
    assert (ep.plan.method, ep.plan.plan_found, ep.plan.stats) == ("ours", True, episode["plan"].stats)
    for s, t in zip(ep.plan.steps, episode["plan"].steps, strict=True):
        assert (s.skill, s.model) == (t.skill, t.model)
        assert_exact(s.params, t.params, "params")
        assert_exact(s.predicted, t.predicted, "predicted")
    assert_frames_equal(read_frames(out), episode["frames"])
    # message for message the same payloads, on the same topics at the same times
    def messages(path: Path) -> list[tuple[str, int, bytes]]:
        with open(path, "rb") as f:
            return [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(f).iter_messages(log_time_order=True)]

    assert messages(out) == messages(good_file)


def test_salvage_of_a_flipped_byte_keeps_the_chunks_before_it_and_none_after(tmp_path: Path, good_file: Path) -> None:
    data = bytearray(good_file.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a compressed chunk, as in test_flipped_byte_is_detected
    src = tmp_path / "flipped.mcap"
    src.write_bytes(bytes(data))
    out = tmp_path / "salvaged.mcap"
    n = salvage_episode(src, out)
    assert 0 < n < 2 * N_FRAMES + 3  # the damaged chunk and all after it left behind
    assert not [i for i in check_episode(out) if i.severity == "error"]
    with open(out, "rb") as f:
        (note,) = [m.metadata for m in make_reader(f).iter_metadata() if m.name == episode_format.SALVAGE_METADATA_NAME]
    assert (note["source"], note["messages"]) == ("flipped.mcap", str(n))
    assert note["stopped_by"] != "end of data"  # the damage is named
    with open(good_file, "rb") as f:
        good = {(c.topic, m.log_time): m.data for _s, c, m in make_reader(f).iter_messages()}
    with open(out, "rb") as f:  # what it kept is what was recorded, byte for byte
        assert all(good[(c.topic, m.log_time)] == m.data for _s, c, m in make_reader(f).iter_messages())


def test_salvage_garbage_raises(tmp_path: Path) -> None:
    src = tmp_path / "junk.mcap"
    src.write_bytes(b"not an mcap file at all")
    with pytest.raises(EpisodeFileError):
        salvage_episode(src, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists() and not (tmp_path / "out.mcap.tmp").exists()


def test_salvage_missing_source_raises(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFileError):
        salvage_episode(tmp_path / "nope.mcap", tmp_path / "out.mcap")
    assert list(tmp_path.iterdir()) == []


def _crafted(seed: int, change) -> dict:
    ep = make_episode(seed=seed, n_frames=60)
    change(ep["transitions"][1])
    return ep


def _set_model(t: Transition) -> None:
    t.predictions[0].model = "teleporter"


CONTENT_CASES = {
    "negative deviation": lambda t: setattr(t.predictions[0], "deviation", -0.01),
    "short params": lambda t: setattr(t, "params", t.params[:2]),
    "unknown skill": lambda t: setattr(t, "skill", "juggle"),
    "unknown model": _set_model,
    "two predictions of a model": lambda t: t.predictions.append(t.predictions[0]),
}


@pytest.mark.parametrize("case", list(CONTENT_CASES))
def test_doctor_refuses_what_augment_refuses(tmp_path: Path, case: str) -> None:
    from pipeline.augment.source import DatasetError, EpisodeTransitions, collect_rows

    ep = _crafted(7, CONTENT_CASES[case])
    path = tmp_path / "episode_000000.mcap"
    write_episode(path, **ep)
    issues = check_episode(path)
    assert [i.code for i in issues if i.severity == "error"] == ["content"]
    assert "transition 1" in issues[0].message
    with pytest.raises(DatasetError):  # and augment refuses the same episode
        collect_rows([EpisodeTransitions("e", "rod-in-box", read_episode(path).transitions)])


def _set_predicted(t: Transition, value) -> None:
    t.predictions[0].predicted = value


PROBLEMS = {  # one change to transition 1, and every problem augment finds in it (doctor's file check
    # stops at a non-finite value first, so these are read from the transition itself)
    "as made": (lambda t: None, []),
    "a deviation of exactly 0": (lambda t: setattr(t.predictions[0], "deviation", 0.0), []),
    "infinite parameters only": (lambda t: setattr(t, "params", np.full(4, np.inf)),
                                 ["non-finite state or parameters (NaN/inf); fix or drop the episode"]),
    "a NaN in the state only": (lambda t: t.state_before.__setitem__(3, np.nan),
                                ["non-finite state or parameters (NaN/inf); fix or drop the episode"]),
    "one prediction NaN": (lambda t: _set_predicted(t, np.full(STATE_DIM, np.nan)),
                           [f"predicted or observed next state of simulator is not {STATE_DIM} finite values; "
                            "fix or drop the episode"]),
    "a short observed next state": (lambda t: setattr(t, "state_after", t.state_after[:5]), [
        f"predicted or observed next state of {m} is not {STATE_DIM} finite values; fix or drop the episode"
        for m in MODELS]),
}


@pytest.mark.parametrize("case", list(PROBLEMS))
def test_augment_finds_each_problem_of_a_transition(case: str) -> None:
    from pipeline.runs.content import transition_problems

    change, want = PROBLEMS[case]
    t = make_episode(seed=7, n_frames=4)["transitions"][1]  # three predictions
    change(t)
    assert list(transition_problems(t)) == want


def test_doctor_ok_episode_is_accepted_by_augment(good_file: Path) -> None:
    from pipeline.augment.source import EpisodeTransitions, collect_rows

    assert check_episode(good_file) == []
    rows, _ = collect_rows([EpisodeTransitions("e", "rod-in-box", read_episode(good_file).transitions)])
    assert sum(len(r) for r in rows.values()) == 5  # 2 + 3 predictions


@pytest.mark.parametrize("t, ns", [(0.0, 0), (1.5, 1_500_000_000), (2.0000000004, 2_000_000_000), (3e-9, 3)])
def test_simulated_time_becomes_nanoseconds(t, ns):
    from pipeline.runs.codec import to_ns

    assert to_ns(t) == ns


@pytest.mark.parametrize("t", [-1e-9, -1.0, math.inf, math.nan])
def test_a_time_before_the_start_or_not_finite_is_no_stamp(t):
    from pipeline.runs.codec import to_ns

    with pytest.raises(ValueError, match="simulated time must be finite and >= 0"):
        to_ns(t)
