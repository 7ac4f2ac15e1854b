"""The episode file format: topics, names, limits, the one error type, metadata encoding.

Layout: one ROS 2 MCAP per episode, profile `ros2`, every channel a `ros2msg`
schema with `cdr` messages, so rosbags / Foxglove / `ros2 bag` read it without this project's code.
Topics `/tf`, `/joint_states`, `/mde/transition`, `/mde/plan`; a metadata record `episode`. Log times
are simulated time in ns from an episode base time of 0.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType

from pipeline.runs import typestore as tsm
from pipeline.runs.schemas import EpisodeMetadata
from planner.constants import SCHEMA_VERSION
from planner.errors import UserError
from planner.records import Frame, PlanRecord, Transition
from planner.schema import validate
from planner.state import layout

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
TF_MIN_RATE_HZ = 20.0  # the file contract: /tf at >= 20 Hz of simulated time during execution


class EpisodeFileError(UserError):
    """An episode file that cannot be used: damaged, not an episode, or another schema version."""


@dataclass
class Episode:
    path: Path
    metadata: dict[str, Any]
    n_frames: int
    transitions: list[Transition]
    plan: PlanRecord


def json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def dumps(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=json_default)


def one_line(text: str) -> str:
    return " ".join(str(text).split())



def encode_metadata(metadata: dict[str, Any]) -> dict[str, str]:
    """mcap metadata is str -> str: strings stay readable, everything else is JSON."""
    out: dict[str, str] = {}
    json_keys = []
    for key, value in metadata.items():
        if isinstance(value, str):
            out[str(key)] = value
        else:
            out[str(key)] = dumps(value)
            json_keys.append(str(key))
    out[JSON_KEYS_FIELD] = dumps(sorted(json_keys))
    return out


def decode_metadata(raw: dict[str, str]) -> dict[str, Any]:
    if JSON_KEYS_FIELD in raw:
        json_keys = set(json.loads(raw[JSON_KEYS_FIELD]))
        return {k: json.loads(v) if k in json_keys else v for k, v in raw.items() if k != JSON_KEYS_FIELD}
    return {k: _maybe_json(v) for k, v in raw.items()}  # a file written by other tools


def _maybe_json(value: str) -> Any:
    try:
        return json.loads(value)
    except ValueError:
        return value


def episode_metadata(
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
    return encode_metadata(md)


class EpisodeVersionError(EpisodeFileError):
    """An episode file of another schema version."""


def version_error(path: Path, version: Any) -> EpisodeFileError:
    return EpisodeVersionError(
        f"{path}: episode schema version {version!r}, but this pipeline reads version {SCHEMA_VERSION}; "
        "re-record it with this version (pipe collect) or read it with the pipeline version that wrote it"
    )


METADATA_FIX = "run `pipe doctor` on its run, or collect the episode again"


def checked_metadata(path: Path, raw: dict[str, str]) -> dict[str, Any]:
    """The `episode` metadata record decoded, of this schema version, and checked against its declared
    schema (EpisodeMetadata): the one door of an episode file's metadata."""
    try:
        metadata = decode_metadata(raw)
    except (ValueError, TypeError, RecursionError) as exc:  # json_keys not a list of names, a value not JSON
        raise EpisodeFileError(f"{path}: `{METADATA_NAME}` metadata is not valid JSON ({one_line(str(exc))}); "
                               f"{METADATA_FIX}") from None
    validate(EpisodeMetadata, metadata, path, METADATA_FIX, error=EpisodeFileError,
             version_error=lambda _: version_error(path, metadata.get("schema_version")))
    return metadata
