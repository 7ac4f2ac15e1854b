"""Writing episode files: crash-safe (atomic rename), small zstd chunks with CRCs, channels for every topic."""

from __future__ import annotations

from collections import Counter
from itertools import pairwise
from pathlib import Path
from typing import IO, Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from pipeline.atomic import atomic_output
from pipeline.runs import typestore as tsm
from pipeline.runs.codec import joint_state_msg, plan_msg, tf_msg, to_ns, transition_msg
from pipeline.runs.format import (
    CHUNK_SIZE, COMPRESSION, LIBRARY, METADATA_NAME, PROFILE, TOPIC_JOINT_STATES, TOPIC_PLAN, TOPIC_TF,
    TOPIC_TRANSITION, TOPIC_TYPES, episode_metadata,
)
from planner.constants import SCHEMA_VERSION
from planner.digest import sha256_file
from planner.records import Frame, PlanRecord, Transition


def _require_monotonic(name: str, times: list[float]) -> None:
    if any(b < a for a, b in pairwise(times)):
        raise ValueError(f"{name} times must not decrease (log times are monotonic per topic)")


def _episode_messages(
    frames: list[Frame], transitions: list[Transition], plan: PlanRecord
) -> list[tuple[int, str, Any]]:
    """All messages as (log_time_ns, topic, msg), merged in time order so chunks cover time spans."""
    _require_monotonic("frame", [f.t for f in frames])
    _require_monotonic("transition t_end", [t.t_end for t in transitions])
    messages: list[tuple[int, str, Any]] = [(0, TOPIC_PLAN, plan_msg(plan))]
    for frame in frames:
        messages.append((to_ns(frame.t), TOPIC_TF, tf_msg(frame)))
        messages.append((to_ns(frame.t), TOPIC_JOINT_STATES, joint_state_msg(frame)))
    messages.extend((to_ns(t.t_end), TOPIC_TRANSITION, transition_msg(t)) for t in transitions)
    messages.sort(key=lambda m: m[0])  # stable: per-topic order is kept
    return messages


def new_writer(f: IO[bytes], profile: str = PROFILE, library: str | None = None) -> Writer:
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
    encoded_md = episode_metadata(metadata, frames, transitions)
    with atomic_output(path) as f:
        w = new_writer(f)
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


