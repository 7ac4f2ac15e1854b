"""Reading episode files: metadata, whole episodes, frames.

The mcap library raises many unrelated exception types on damaged files (struct.error,
EndOfFile, RecordLengthLimitExceeded, zstd errors, CRCValidationError which is a ValueError),
so every read converts any failure into one `EpisodeFileError` naming the file and what to do.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import EndOfFile, InvalidMagic, RecordLengthLimitExceeded
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap.stream_reader import CRCValidationError
from mcap.well_known import MessageEncoding, SchemaEncoding

from pipeline.readable import special_kind
from pipeline.runs import typestore as tsm
from pipeline.runs.codec import frame_from_msgs, plan_from_msg, transition_from_msg
from pipeline.runs.format import (
    METADATA_NAME, RECORD_SIZE_LIMIT, TOPIC_JOINT_STATES, TOPIC_PLAN, TOPIC_TF, TOPIC_TRANSITION, Episode,
    EpisodeFileError, checked_metadata, one_line,
)
from planner.records import Frame, PlanRecord, Transition


def error_advice(exc: BaseException) -> str:
    """What to do about a failure `describe_error` explains."""
    if isinstance(exc, (EndOfFile, struct.error, RecordLengthLimitExceeded)):
        return "run `pipe doctor RUN --repair` to salvage its readable prefix, or collect the episode again"
    if isinstance(exc, OSError):
        return "check the path"
    return "re-record the episode"


def describe_error(exc: BaseException) -> str:
    """A short human reason for an mcap/zstd/OS failure."""
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    if isinstance(exc, IsADirectoryError):
        return "is a directory, not an MCAP file"
    if isinstance(exc, InvalidMagic):
        return "not an MCAP file (bad magic bytes)"
    if isinstance(exc, CRCValidationError):
        return f"checksum mismatch, the file is corrupted ({one_line(str(exc))})"
    if isinstance(exc, (EndOfFile, struct.error, RecordLengthLimitExceeded)):
        return "truncated, unfinished or corrupt (a record runs past the end of the file)"
    if type(exc).__module__.startswith("zstandard") or "zstd" in type(exc).__name__.lower():
        return f"compressed chunk is corrupt ({one_line(str(exc))})"
    return f"corrupt, or not an episode of this pipeline ({type(exc).__name__}: {one_line(str(exc))})"


@contextlib.contextmanager
def file_errors(path: Path, action: str) -> Iterator[None]:
    """Turn any failure while reading `path` into one EpisodeFileError naming the file."""
    try:
        yield
    except EpisodeFileError:
        raise
    except Exception as exc:  # mcap raises unrelated types; see module doc
        raise EpisodeFileError(f"{path}: cannot {action}: {describe_error(exc)}; {error_advice(exc)}") from exc


# the smallest MCAP file: magic, a header with empty profile and library, a footer, magic
MIN_MCAP_BYTES = 8 + (1 + 8 + 4 + 4) + (1 + 8 + 8 + 8 + 4) + 8


def check_nonempty(path: Path) -> None:
    """An episode file is a regular file of at least MIN_MCAP_BYTES (a shorter one is cut, and mcap's
    own error on it is a seek's)."""
    kind = special_kind(path)
    if kind is not None:
        raise EpisodeFileError(f"{path}: is {kind}, not an MCAP file; give the episode file itself")
    size = path.stat().st_size if path.is_file() else None  # a missing file or a folder: the reader says so
    if size == 0:
        raise EpisodeFileError(f"{path}: empty file (0 bytes); delete it and re-record the episode")
    if size is not None and size < MIN_MCAP_BYTES:
        raise EpisodeFileError(f"{path}: {size} bytes, shorter than any MCAP file: truncated; "
                               "collect the episode again")


def seeking_reader(f: IO[bytes], validate_crcs: bool = False) -> SeekingReader:
    return SeekingReader(f, validate_crcs=validate_crcs, record_size_limit=RECORD_SIZE_LIMIT)


def episode_metadata_raw(path: Path, reader: SeekingReader) -> dict[str, str]:
    for record in reader.iter_metadata():
        if record.name == METADATA_NAME:
            return dict(record.metadata)
    raise EpisodeFileError(
        f"{path}: no `{METADATA_NAME}` metadata record; not an episode file of this pipeline"
    )


def read_episode_metadata(path: Path) -> dict[str, Any]:
    """The decoded and checked `episode` metadata, read through the summary's index (no messages read)."""
    path = Path(path)
    check_nonempty(path)
    with file_errors(path, "read metadata"), open(path, "rb") as f:
        raw = episode_metadata_raw(path, seeking_reader(f))
    return checked_metadata(path, raw)


def decode_message(path: Path, schema: Schema | None, channel: Channel, data: bytes) -> Any:
    if (
        schema is None
        or schema.encoding != SchemaEncoding.ROS2
        or channel.message_encoding != MessageEncoding.CDR
    ):
        raise EpisodeFileError(f"{path}: channel {channel.topic} is not ros2msg/cdr")
    return tsm.typestore().deserialize_cdr(data, schema.name)


def iter_decoded(path: Path, reader: SeekingReader, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    for schema, channel, message in reader.iter_messages(topics=topics):
        yield channel.topic, message.log_time, decode_message(path, schema, channel, message.data)


def read_episode(path: Path) -> Episode:
    """Read a whole episode; any damage or a schema-version mismatch raises EpisodeFileError."""
    path = Path(path)
    check_nonempty(path)
    n_frames = 0
    transitions: list[Transition] = []
    plans: list[PlanRecord] = []
    with file_errors(path, "read episode"), open(path, "rb") as f:
        reader = seeking_reader(f, validate_crcs=True)  # a crc32 per chunk; silent garbage is worse
        metadata = checked_metadata(path, episode_metadata_raw(path, reader))
        for topic, _t, msg in iter_decoded(path, reader, [TOPIC_TF, TOPIC_TRANSITION, TOPIC_PLAN]):
            if topic == TOPIC_TF:
                n_frames += 1
            elif topic == TOPIC_TRANSITION:
                transitions.append(transition_from_msg(msg))
            else:
                plans.append(plan_from_msg(msg))
    if len(plans) != 1:
        raise EpisodeFileError(
            f"{path}: {len(plans)} messages on {TOPIC_PLAN}, expected 1; re-record the episode"
        )
    return Episode(path=path, metadata=metadata, n_frames=n_frames, transitions=transitions, plan=plans[0])


def read_frames(path: Path) -> list[Frame]:
    """The /tf and /joint_states samples paired back into Frames (for replay and plots)."""
    path = Path(path)
    check_nonempty(path)
    tfs: list[Any] = []
    joints: list[Any] = []
    with file_errors(path, "read frames"), open(path, "rb") as f:
        reader = seeking_reader(f, validate_crcs=True)
        checked_metadata(path, episode_metadata_raw(path, reader))
        for topic, _t, msg in iter_decoded(path, reader, [TOPIC_TF, TOPIC_JOINT_STATES]):
            (tfs if topic == TOPIC_TF else joints).append(msg)
    if len(tfs) != len(joints):
        raise EpisodeFileError(
            f"{path}: {len(tfs)} /tf but {len(joints)} /joint_states messages; frames do not pair"
        )
    return [frame_from_msgs(tf, js) for tf, js in zip(tfs, joints, strict=True)]


