"""Episode files: one ROS 2 MCAP per episode, written crash-safely, read back, checked, salvaged.

Layout (DESIGN.md "Files"): profile `ros2`, every channel a `ros2msg` schema with `cdr`
messages, so rosbags / Foxglove / `ros2 bag` read it without this project's code. Topics
`/tf`, `/joint_states`, `/mde/transition`, `/mde/plan`; a metadata record `episode`.
Log times are simulated time in ns from an episode base time of 0.

The mcap library raises many unrelated exception types on damaged files (struct.error,
EndOfFile, RecordLengthLimitExceeded, zstd errors, CRCValidationError which is a ValueError),
so every read converts any failure into one `EpisodeFileError` naming the file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import EndOfFile, InvalidMagic, RecordLengthLimitExceeded
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, DataEnd, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from pipeline.atomic import atomic_output
from planner.constants import SCHEMA_VERSION
from planner.errors import UserError
from planner.records import Frame, ModelPrediction, PlanRecord, PlanStep, Transition
from planner.state import layout

from . import typestore as tsm

TOPIC_TF = "/tf"
TOPIC_JOINT_STATES = "/joint_states"
TOPIC_TRANSITION = "/mde/transition"
TOPIC_PLAN = "/mde/plan"
TOPIC_TYPES = {
    TOPIC_PLAN: tsm.PLAN,
    TOPIC_TF: tsm.TF_MESSAGE,
    TOPIC_JOINT_STATES: tsm.JOINT_STATE,
    TOPIC_TRANSITION: tsm.TRANSITION,
}
METADATA_NAME = "episode"
SALVAGE_METADATA_NAME = "salvage"
JSON_KEYS_FIELD = "json_keys"  # metadata key listing which values are JSON-encoded
WORLD_FRAME = "world"
PROFILE = "ros2"
LIBRARY = "mde-pipeline"

# Small chunks bound what a crash loses (a chunk still in memory is gone).
CHUNK_SIZE = 32 * 1024
COMPRESSION = CompressionType.ZSTD
# No record of ours comes near this; a lower bound than mcap's 4 GiB keeps garbage lengths cheap.
RECORD_SIZE_LIMIT = 256 * 2**20
TF_MIN_RATE_HZ = 20.0  # DESIGN.md: /tf at >= 20 Hz of simulated time during execution
_RATE_TOL_S = 1e-6  # float jitter in sampled stamps


class EpisodeFileError(UserError):
    """An episode file that cannot be used: damaged, not an episode, or another schema version."""


@dataclass
class Episode:
    path: Path
    metadata: dict[str, Any]
    n_frames: int
    transitions: list[Transition]
    plan: PlanRecord


@dataclass(frozen=True)
class Issue:
    severity: str  # 'error' | 'warning'
    code: str
    message: str


# --------------------------------------------------------------------------- small helpers


def sha256_file(path: Path | str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _ns(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"simulated time must be finite and >= 0, got {t}")
    return int(round(t * 1e9))


def _f64(values: Any) -> np.ndarray:
    """rosbags serialises primitive sequences only from numpy arrays (lists fail)."""
    return np.asarray([] if values is None else values, dtype=np.float64).reshape(-1)


def _owned(values: Any) -> np.ndarray:
    """A copy: deserialised arrays are views into the raw message buffer."""
    return np.array(values, dtype=np.float64)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def _dumps(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=_json_default)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


# --------------------------------------------------------------------------- metadata


def _encode_metadata(metadata: dict[str, Any]) -> dict[str, str]:
    """mcap metadata is str -> str: strings stay readable, everything else is JSON."""
    out: dict[str, str] = {}
    json_keys = []
    for key, value in metadata.items():
        if isinstance(value, str):
            out[str(key)] = value
        else:
            out[str(key)] = _dumps(value)
            json_keys.append(str(key))
    out[JSON_KEYS_FIELD] = _dumps(sorted(json_keys))
    return out


def _decode_metadata(raw: dict[str, str]) -> dict[str, Any]:
    if JSON_KEYS_FIELD in raw:
        json_keys = set(json.loads(raw[JSON_KEYS_FIELD]))
        return {k: json.loads(v) if k in json_keys else v for k, v in raw.items() if k != JSON_KEYS_FIELD}
    return {k: _maybe_json(v) for k, v in raw.items()}  # a file written by other tools


def _maybe_json(value: str) -> Any:
    try:
        return json.loads(value)
    except ValueError:
        return value


def _episode_metadata(
    metadata: dict[str, Any], frames: list[Frame], transitions: list[Transition]
) -> dict[str, str]:
    # The writer owns these keys: they describe the file itself, not the run.
    md = {
        **metadata,
        "schema_version": SCHEMA_VERSION,
        "state_layout": layout(),
        "n_frames": len(frames),
        "n_transitions": len(transitions),
    }
    return _encode_metadata(md)


def _version_error(path: Path, version: Any) -> EpisodeFileError:
    return EpisodeFileError(
        f"{path}: episode schema version {version!r}, but this pipeline reads version {SCHEMA_VERSION}; "
        "re-record it with this version (pipe collect) or read it with the pipeline version that wrote it"
    )


def _check_version(path: Path, metadata: dict[str, Any]) -> None:
    if metadata.get("schema_version") != SCHEMA_VERSION:
        raise _version_error(path, metadata.get("schema_version"))


# --------------------------------------------------------------------------- records -> ROS messages


def _header(t: float, frame_id: str = WORLD_FRAME) -> Any:
    types = tsm.typestore().types
    ns = _ns(t)
    stamp = types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def _tf_msg(frame: Frame) -> Any:
    types = tsm.typestore().types
    header = _header(frame.t)
    transforms = [
        types["geometry_msgs/msg/TransformStamped"](
            header=header,
            child_frame_id=name,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=types["geometry_msgs/msg/Quaternion"](
                    x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                ),
            ),
        )
        for name, (p, q) in frame.poses.items()
    ]
    return types[tsm.TF_MESSAGE](transforms=transforms)


def _joint_state_msg(frame: Frame) -> Any:
    return tsm.typestore().types[tsm.JOINT_STATE](
        header=_header(frame.t, frame_id=""),
        name=list(frame.joint_names),
        position=_f64(frame.joint_positions),
        velocity=_f64(frame.joint_velocities),
        effort=_f64([]),
    )


def _transition_msg(tr: Transition) -> Any:
    types = tsm.typestore().types
    predictions = [
        types[tsm.MODEL_PREDICTION](
            model=p.model,
            predicted=_f64(p.predicted),
            deviation=float(p.deviation),
            compute_time_s=float(p.compute_time_s),
        )
        for p in tr.predictions
    ]
    return types[tsm.TRANSITION](
        header=_header(tr.t_end),
        index=int(tr.index),
        skill=tr.skill,
        params=_f64(tr.params),
        state_before=_f64(tr.state_before),
        state_after=_f64(tr.state_after),
        true_before=_f64(tr.true_before),
        true_after=_f64(tr.true_after),
        terminated=bool(tr.terminated),
        exec_time_s=float(tr.exec_time_s),
        t_start=float(tr.t_start),
        t_end=float(tr.t_end),
        predictions=predictions,
    )


def _plan_msg(plan: PlanRecord) -> Any:
    types = tsm.typestore().types
    steps = [
        types[tsm.PLAN_STEP](skill=s.skill, params=_f64(s.params), model=s.model, predicted=_f64(s.predicted))
        for s in plan.steps
    ]
    return types[tsm.PLAN](
        header=_header(0.0),
        method=plan.method,
        plan_found=bool(plan.plan_found),
        steps=steps,
        stats_json=_dumps(plan.stats),
    )


# --------------------------------------------------------------------------- ROS messages -> records


def _transition_from_msg(msg: Any) -> Transition:
    return Transition(
        index=int(msg.index),
        skill=msg.skill,
        params=_owned(msg.params),
        state_before=_owned(msg.state_before),
        state_after=_owned(msg.state_after),
        terminated=bool(msg.terminated),
        exec_time_s=float(msg.exec_time_s),
        t_start=float(msg.t_start),
        t_end=float(msg.t_end),
        predictions=[
            ModelPrediction(
                model=p.model,
                predicted=_owned(p.predicted),
                deviation=float(p.deviation),
                compute_time_s=float(p.compute_time_s),
            )
            for p in msg.predictions
        ],
        true_before=_owned(msg.true_before) if len(msg.true_before) else None,
        true_after=_owned(msg.true_after) if len(msg.true_after) else None,
    )


def _plan_from_msg(msg: Any) -> PlanRecord:
    return PlanRecord(
        method=msg.method,
        plan_found=bool(msg.plan_found),
        steps=[
            PlanStep(skill=s.skill, params=_owned(s.params), model=s.model, predicted=_owned(s.predicted))
            for s in msg.steps
        ],
        stats=json.loads(msg.stats_json) if msg.stats_json else {},
    )


def _frame_from_msgs(tf: Any, joints: Any) -> Frame:
    stamp = tf.transforms[0].header.stamp if tf.transforms else joints.header.stamp
    poses = {
        ts.child_frame_id: (
            (ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z),
            (
                ts.transform.rotation.x,
                ts.transform.rotation.y,
                ts.transform.rotation.z,
                ts.transform.rotation.w,
            ),
        )
        for ts in tf.transforms
    }
    return Frame(
        t=stamp.sec + stamp.nanosec * 1e-9,
        poses=poses,
        joint_names=tuple(joints.name),
        joint_positions=tuple(float(x) for x in joints.position),
        joint_velocities=tuple(float(x) for x in joints.velocity),
    )


# --------------------------------------------------------------------------- writing


def _require_monotonic(name: str, times: list[float]) -> None:
    if any(b < a for a, b in pairwise(times)):
        raise ValueError(f"{name} times must not decrease (log times are monotonic per topic)")


def _episode_messages(
    frames: list[Frame], transitions: list[Transition], plan: PlanRecord
) -> list[tuple[int, str, Any]]:
    """All messages as (log_time_ns, topic, msg), merged in time order so chunks cover time spans."""
    _require_monotonic("frame", [f.t for f in frames])
    _require_monotonic("transition t_end", [t.t_end for t in transitions])
    messages: list[tuple[int, str, Any]] = [(0, TOPIC_PLAN, _plan_msg(plan))]
    for frame in frames:
        messages.append((_ns(frame.t), TOPIC_TF, _tf_msg(frame)))
        messages.append((_ns(frame.t), TOPIC_JOINT_STATES, _joint_state_msg(frame)))
    messages.extend((_ns(t.t_end), TOPIC_TRANSITION, _transition_msg(t)) for t in transitions)
    messages.sort(key=lambda m: m[0])  # stable: per-topic order is kept
    return messages


def _new_writer(f: IO[bytes], profile: str = PROFILE, library: str | None = None) -> Writer:
    w = Writer(f, chunk_size=CHUNK_SIZE, compression=COMPRESSION, enable_data_crcs=True)
    w.start(profile=profile, library=library or f"{LIBRARY} schema {SCHEMA_VERSION}")
    return w


def _register_channels(w: Writer) -> dict[str, int]:
    # Every topic gets a channel even with no messages, so "required topics present" is checkable.
    channels = {}
    for topic, typename in TOPIC_TYPES.items():
        schema_id = w.register_schema(typename, SchemaEncoding.ROS2, tsm.msgdef(typename).encode())
        channels[topic] = w.register_channel(topic, MessageEncoding.CDR, schema_id)
    return channels


def write_episode(
    path: Path,
    *,
    metadata: dict[str, Any],
    frames: list[Frame],
    transitions: list[Transition],
    plan: PlanRecord,
) -> str:
    """Write one episode MCAP atomically; returns the sha256 hex of the final file."""
    path = Path(path)
    store = tsm.typestore()
    messages = _episode_messages(frames, transitions, plan)
    encoded_md = _episode_metadata(metadata, frames, transitions)
    with atomic_output(path) as f:
        w = _new_writer(f)
        w.add_metadata(METADATA_NAME, encoded_md)  # first, so even a truncated file keeps it
        channels = _register_channels(w)
        sequence: Counter[str] = Counter()
        for t_ns, topic, msg in messages:
            data = bytes(store.serialize_cdr(msg, TOPIC_TYPES[topic]))
            w.add_message(
                channels[topic], log_time=t_ns, publish_time=t_ns, data=data, sequence=sequence[topic]
            )
            sequence[topic] += 1
        w.finish()
    return sha256_file(path)


# --------------------------------------------------------------------------- reading


def _advice(exc: BaseException) -> str:
    """What to do about a failure `_describe` explains."""
    if isinstance(exc, (EndOfFile, struct.error, RecordLengthLimitExceeded)):
        return "run `pipe doctor RUN --repair` to salvage its readable prefix, or collect the episode again"
    if isinstance(exc, OSError):
        return "check the path"
    return "re-record the episode"


def _describe(exc: BaseException) -> str:
    """A short human reason for an mcap/zstd/OS failure."""
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    if isinstance(exc, IsADirectoryError):
        return "is a directory, not an MCAP file"
    if isinstance(exc, InvalidMagic):
        return "not an MCAP file (bad magic bytes)"
    if isinstance(exc, CRCValidationError):
        return f"checksum mismatch, the file is corrupted ({_one_line(str(exc))})"
    if isinstance(exc, (EndOfFile, struct.error, RecordLengthLimitExceeded)):
        return "truncated, unfinished or corrupt (a record runs past the end of the file)"
    if type(exc).__module__.startswith("zstandard") or "zstd" in type(exc).__name__.lower():
        return f"compressed chunk is corrupt ({_one_line(str(exc))})"
    return f"{type(exc).__name__}: {_one_line(str(exc))}"


@contextlib.contextmanager
def _file_errors(path: Path, action: str) -> Iterator[None]:
    """Turn any failure while reading `path` into one EpisodeFileError naming the file."""
    try:
        yield
    except EpisodeFileError:
        raise
    except Exception as exc:  # mcap raises unrelated types; see module doc
        raise EpisodeFileError(f"{path}: cannot {action}: {_describe(exc)}; {_advice(exc)}") from exc


def _check_nonempty(path: Path) -> None:
    if path.is_file() and path.stat().st_size == 0:
        raise EpisodeFileError(f"{path}: empty file (0 bytes); delete it and re-record the episode")


def _seeking_reader(f: IO[bytes], validate_crcs: bool = False) -> SeekingReader:
    return SeekingReader(f, validate_crcs=validate_crcs, record_size_limit=RECORD_SIZE_LIMIT)


def _episode_metadata_raw(path: Path, reader: SeekingReader) -> dict[str, str]:
    for record in reader.iter_metadata():
        if record.name == METADATA_NAME:
            return dict(record.metadata)
    raise EpisodeFileError(
        f"{path}: no `{METADATA_NAME}` metadata record; not an episode file of this pipeline"
    )


def read_episode_metadata(path: Path, *, check_version: bool = True) -> dict[str, Any]:
    """The decoded `episode` metadata, read through the summary's index (no messages read)."""
    path = Path(path)
    _check_nonempty(path)
    with _file_errors(path, "read metadata"), open(path, "rb") as f:
        metadata = _decode_metadata(_episode_metadata_raw(path, _seeking_reader(f)))
    if check_version:
        _check_version(path, metadata)
    return metadata


def _decode(path: Path, schema: Schema | None, channel: Channel, data: bytes) -> Any:
    if (
        schema is None
        or schema.encoding != SchemaEncoding.ROS2
        or channel.message_encoding != MessageEncoding.CDR
    ):
        raise EpisodeFileError(f"{path}: channel {channel.topic} is not ros2msg/cdr")
    return tsm.typestore().deserialize_cdr(data, schema.name)


def _iter_decoded(path: Path, reader: SeekingReader, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    for schema, channel, message in reader.iter_messages(topics=topics):
        yield channel.topic, message.log_time, _decode(path, schema, channel, message.data)


def read_episode(path: Path) -> Episode:
    """Read a whole episode; any damage or a schema-version mismatch raises EpisodeFileError."""
    path = Path(path)
    _check_nonempty(path)
    n_frames = 0
    transitions: list[Transition] = []
    plans: list[PlanRecord] = []
    with _file_errors(path, "read episode"), open(path, "rb") as f:
        reader = _seeking_reader(f, validate_crcs=True)  # a crc32 per chunk; silent garbage is worse
        metadata = _decode_metadata(_episode_metadata_raw(path, reader))
        _check_version(path, metadata)
        for topic, _t, msg in _iter_decoded(path, reader, [TOPIC_TF, TOPIC_TRANSITION, TOPIC_PLAN]):
            if topic == TOPIC_TF:
                n_frames += 1
            elif topic == TOPIC_TRANSITION:
                transitions.append(_transition_from_msg(msg))
            else:
                plans.append(_plan_from_msg(msg))
    if len(plans) != 1:
        raise EpisodeFileError(
            f"{path}: {len(plans)} messages on {TOPIC_PLAN}, expected 1; re-record the episode"
        )
    return Episode(path=path, metadata=metadata, n_frames=n_frames, transitions=transitions, plan=plans[0])


def read_frames(path: Path) -> list[Frame]:
    """The /tf and /joint_states samples paired back into Frames (for replay and plots)."""
    path = Path(path)
    _check_nonempty(path)
    tfs: list[Any] = []
    joints: list[Any] = []
    with _file_errors(path, "read frames"), open(path, "rb") as f:
        reader = _seeking_reader(f, validate_crcs=True)
        _check_version(path, _decode_metadata(_episode_metadata_raw(path, reader)))
        for topic, _t, msg in _iter_decoded(path, reader, [TOPIC_TF, TOPIC_JOINT_STATES]):
            (tfs if topic == TOPIC_TF else joints).append(msg)
    if len(tfs) != len(joints):
        raise EpisodeFileError(
            f"{path}: {len(tfs)} /tf but {len(joints)} /joint_states messages; frames do not pair"
        )
    return [_frame_from_msgs(tf, js) for tf, js in zip(tfs, joints, strict=True)]


# --------------------------------------------------------------------------- doctor


@dataclass
class _Scan:
    """What one pass over every message found."""

    counts: Counter[str] = field(default_factory=Counter)
    tf_times: list[float] = field(default_factory=list)
    transitions: list[Transition] = field(default_factory=list)
    decode_errors: list[str] = field(default_factory=list)


def _error(code: str, message: str) -> Issue:
    return Issue("error", code, message)


def _warning(code: str, message: str) -> Issue:
    return Issue("warning", code, message)


def _check_header(path: Path) -> list[Issue]:
    if not path.exists():
        return [_error("missing", "file does not exist")]
    if not path.is_file():
        return [_error("unreadable", "not a regular file")]
    if path.stat().st_size == 0:
        return [_error("empty", "zero-byte file; delete it and re-record the episode")]
    try:
        with open(path, "rb") as f:
            header = next(StreamReader(f, record_size_limit=RECORD_SIZE_LIMIT).records)
    except Exception as exc:
        return [_error("not-mcap", f"no valid MCAP header: {_describe(exc)}")]
    if not isinstance(header, Header):
        return [_error("not-mcap", "first record is not an MCAP header")]
    if header.profile != PROFILE:
        return [_error("profile", f"MCAP profile is {header.profile!r}, expected {PROFILE!r}")]
    return []


def _readable_messages(path: Path) -> int:
    """How many messages a salvage could recover (streams the prefix, stops at the damage)."""
    n = 0
    with contextlib.suppress(Exception), open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT).records:
            n += isinstance(record, Message)
    return n


def _check_summary(path: Path) -> list[Issue]:
    try:
        with open(path, "rb") as f:
            summary = _seeking_reader(f).get_summary()
    except Exception as exc:
        n = _readable_messages(path)
        return [
            _error(
                "truncated", f"no readable summary: {_describe(exc)}; " + (
                    f"{n} messages are readable: `pipe doctor --repair` salvages them" if n else
                    "no message is readable: collect the episode again")
            )
        ]
    if summary is None:
        return [_error("no-summary", "no summary section (the writer did not finish)")]
    issues = []
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if (
            schema is None
            or schema.encoding != SchemaEncoding.ROS2
            or channel.message_encoding != MessageEncoding.CDR
        ):
            issues.append(
                _error("encoding", f"channel {channel.topic} is not a ros2msg schema with cdr messages")
            )
        elif channel.topic in TOPIC_TYPES and schema.name != TOPIC_TYPES[channel.topic]:
            issues.append(
                _error(
                    "topic-type",
                    f"{channel.topic} has type {schema.name}, expected {TOPIC_TYPES[channel.topic]}",
                )
            )
    topics = {c.topic for c in summary.channels.values()}
    issues += [
        _error("missing-topic", f"required topic {t} is absent") for t in TOPIC_TYPES if t not in topics
    ]
    return issues


def _check_metadata(path: Path) -> tuple[list[Issue], dict[str, Any] | None, bool]:
    """Issues, the decoded `episode` metadata (None if unusable) and whether the file was salvaged."""
    try:
        with open(path, "rb") as f:
            records = {m.name: dict(m.metadata) for m in _seeking_reader(f).iter_metadata()}
    except Exception as exc:
        return [_error("metadata", f"metadata unreadable: {_describe(exc)}")], None, False
    salvaged = SALVAGE_METADATA_NAME in records
    if METADATA_NAME not in records:
        return [_error("no-metadata", f"no `{METADATA_NAME}` metadata record")], None, salvaged
    try:
        metadata = _decode_metadata(records[METADATA_NAME])
    except ValueError as exc:
        return (
            [_error("metadata", f"`{METADATA_NAME}` metadata is not valid JSON: {_one_line(str(exc))}")],
            None,
            salvaged,
        )
    if metadata.get("schema_version") != SCHEMA_VERSION:
        version = metadata.get("schema_version")
        msg = f"schema version {version!r}, this pipeline reads {SCHEMA_VERSION}; re-record it"
        return [_error("schema-version", msg)], None, salvaged
    issues = [] if "state_layout" in metadata else [_warning("metadata", "metadata has no state_layout")]
    return issues, metadata, salvaged


def _scan_messages(path: Path) -> tuple[list[Issue], _Scan]:
    """Read and decode every message with CRC checks on (chunk CRCs, then the data-section CRC)."""
    scan = _Scan()
    try:
        with open(path, "rb") as f:
            for schema, channel, message in _seeking_reader(f, validate_crcs=True).iter_messages(
                log_time_order=False
            ):
                scan.counts[channel.topic] += 1
                _scan_one(path, scan, schema, channel, message)
        with open(path, "rb") as f:
            for _record in StreamReader(f, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT).records:
                pass
    except Exception as exc:
        return [_error("corrupt", f"reading messages failed: {_describe(exc)}; {_advice(exc)}")], scan
    issues = []
    if scan.decode_errors:
        first = scan.decode_errors[0]
        issues.append(
            _error("decode", f"{len(scan.decode_errors)} messages do not deserialise (first: {first})")
        )
    return issues, scan


def _scan_one(path: Path, scan: _Scan, schema: Schema | None, channel: Channel, message: Message) -> None:
    try:
        msg = _decode(path, schema, channel, message.data)
        if channel.topic == TOPIC_TF:
            scan.tf_times.append(message.log_time * 1e-9)
        elif channel.topic == TOPIC_TRANSITION:
            scan.transitions.append(_transition_from_msg(msg))
        elif channel.topic == TOPIC_PLAN:
            json.loads(msg.stats_json or "{}")
    except Exception as exc:
        scan.decode_errors.append(f"{channel.topic} at {message.log_time} ns: {_describe(exc)}")


def _nonfinite_fields(tr: Transition) -> list[str]:
    arrays = {
        "params": tr.params,
        "state_before": tr.state_before,
        "state_after": tr.state_after,
        "true_before": tr.true_before,
        "true_after": tr.true_after,
    }
    for p in tr.predictions:
        arrays[f"{p.model}.predicted"] = p.predicted
        arrays[f"{p.model}.deviation"] = np.array([p.deviation])
        arrays[f"{p.model}.compute_time_s"] = np.array([p.compute_time_s])
    return [name for name, a in arrays.items() if a is not None and not np.all(np.isfinite(a))]


def _check_transitions(scan: _Scan, metadata: dict[str, Any] | None, salvaged: bool) -> list[Issue]:
    issues = []
    for tr in scan.transitions:
        bad = _nonfinite_fields(tr)
        if bad:
            issues.append(
                _error("non-finite", f"transition {tr.index} ({tr.skill}) has NaN/inf in {', '.join(bad)}")
            )
    n = len(scan.transitions)
    expected = (metadata or {}).get("n_transitions")
    if expected is not None and expected != n:
        make = _warning if salvaged else _error
        issues.append(make("transition-count", f"{n} transitions, metadata says {expected}"))
    if [t.index for t in scan.transitions] != list(range(n)):
        issues.append(_warning("transition-index", "transition indices are not 0, 1, 2, ..."))
    if n == 0:
        issues.append(_warning("no-transitions", "no transitions (nothing was executed)"))
    if scan.counts[TOPIC_PLAN] != 1:
        issues.append(_error("plan-count", f"{scan.counts[TOPIC_PLAN]} messages on {TOPIC_PLAN}, expected 1"))
    return issues


def _largest_tf_gap(tf_times: list[float], t_start: float, t_end: float) -> float:
    """Longest stretch of [t_start, t_end] without a /tf sample."""
    inside = [t for t in tf_times if t_start <= t <= t_end]
    points = [t_start, *inside, t_end]
    return max(b - a for a, b in pairwise(points))


def _check_tf_rate(scan: _Scan) -> list[Issue]:
    # Gap-based, not count/duration: a short skill sampled at exactly 20 Hz can hold fewer
    # than 20 * duration samples, depending on where the window falls.
    max_gap = 1.0 / TF_MIN_RATE_HZ + _RATE_TOL_S
    times = sorted(scan.tf_times)
    worst = max(
        ((_largest_tf_gap(times, t.t_start, t.t_end), t) for t in scan.transitions if t.t_end > t.t_start),
        key=lambda g: g[0],
        default=None,
    )
    if worst is None or worst[0] <= max_gap:
        return []
    gap, tr = worst
    return [
        _warning(
            "tf-rate",
            f"/tf below {TF_MIN_RATE_HZ:g} Hz during transition {tr.index} ({tr.skill}): "
            f"{gap:.3f} s without a sample ({1.0 / gap:.1f} Hz)",
        )
    ]


def check_episode(path: Path) -> list[Issue]:
    """Every problem found in one episode file; never raises (a doctor must report, not crash)."""
    path = Path(path)
    try:
        return _check_all(path)
    except Exception as exc:  # a bug here must not hide the file's other problems
        return [_error("internal", f"the check itself failed: {type(exc).__name__}: {_one_line(str(exc))}")]


def _check_all(path: Path) -> list[Issue]:
    issues = _check_header(path)
    if issues:
        return issues
    issues = _check_summary(path)
    if any(i.code in ("truncated", "no-summary") for i in issues):
        return issues
    md_issues, metadata, salvaged = _check_metadata(path)
    issues += md_issues
    if any(i.code == "schema-version" for i in md_issues):
        return issues  # its messages follow other definitions; decoding them would only add noise
    scan_issues, scan = _scan_messages(path)
    issues += scan_issues
    if not scan_issues:
        issues += _check_transitions(scan, metadata, salvaged)
        issues += _check_tf_rate(scan)
    return issues


# --------------------------------------------------------------------------- salvage


@dataclass
class _Copier:
    """Re-registers schemas and channels of a source file in a new writer (ids may change)."""

    writer: Writer
    schemas: dict[int, int] = field(default_factory=dict)
    channels: dict[int, int] = field(default_factory=dict)
    messages: int = 0

    def copy(self, record: Any) -> None:
        w = self.writer
        if isinstance(record, Schema) and record.id not in self.schemas:
            self.schemas[record.id] = w.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel) and record.id not in self.channels:
            schema_id = self.schemas.get(record.schema_id, 0)
            self.channels[record.id] = w.register_channel(
                record.topic, record.message_encoding, schema_id, dict(record.metadata)
            )
        elif isinstance(record, Metadata):
            w.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            w.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
        elif isinstance(record, Message) and record.channel_id in self.channels:
            w.add_message(
                self.channels[record.channel_id],
                log_time=record.log_time,
                publish_time=record.publish_time,
                data=record.data,
                sequence=record.sequence,
            )
            self.messages += 1


def salvage_episode(src: Path, dst: Path) -> int:
    """Copy the readable prefix of a truncated/unfinished MCAP to `dst` (atomically).

    Streams records in file order (sorting by log time would read everything first and so
    fail before yielding anything), stops at the first damaged record, and records a
    `salvage` metadata entry. Returns the number of messages saved.
    """
    src, dst = Path(src), Path(dst)
    _check_nonempty(src)
    with _file_errors(src, "open for salvage"):
        f = open(src, "rb")  # noqa: SIM115 (closed below; the with-block only converts the error)
    with f, atomic_output(dst) as out:
        copier: _Copier | None = None
        stopped_by = "end of data"
        try:
            for record in StreamReader(f, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT).records:
                if isinstance(record, Header):
                    library = f"{LIBRARY} salvage of {record.library}"
                    copier = _Copier(_new_writer(out, profile=record.profile, library=library))
                elif isinstance(record, DataEnd):
                    break  # the summary after this only repeats what was copied
                elif copier is not None:
                    copier.copy(record)
        except Exception as exc:  # the damage: everything before it is kept
            stopped_by = _describe(exc)
        if copier is None:
            raise EpisodeFileError(f"{src}: nothing to salvage ({stopped_by})")
        copier.writer.add_metadata(
            SALVAGE_METADATA_NAME,
            {"source": src.name, "messages": str(copier.messages), "stopped_by": stopped_by},
        )
        copier.writer.finish()
    return copier.messages
