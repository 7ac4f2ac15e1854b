"""`pipe export-bag`: a run's episodes as one rosbag2 folder (MCAP storage), for `ros2 bag play`.

Messages are copied from the episode files as they are (same types, from
pipeline/runs/typestore.py); only time moves: the episodes are laid end to end, each starting
`EPISODE_GAP_S` after the previous one ends, and header stamps move with their log times so tf
buffers see one monotonic clock. Fields that are episode-relative by definition
(`Transition.t_start`/`t_end`) keep their meaning. The folder is written under a hidden name and
renamed when complete.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from mcap.reader import make_reader
from rosbags.rosbag2 import StoragePlugin, Writer

from pipeline import atomic
from pipeline.bags.export_record import CUSTOM_DATA_KEY, read_export_record
from pipeline.reporting import SILENT, Reporter
from pipeline.runs import typestore as tsm
from pipeline.runs.format import TOPIC_TYPES, EpisodeFileError
from pipeline.runs.manifest import EPISODES
from pipeline.runs.reader import read_episode_metadata
from pipeline.runs.kinds import require_run_dir
from pipeline.runs.run_dir import listed_episodes
from planner.constants import SCHEMA_VERSION
from planner.digest import sha256_file
from planner.errors import UserError
from planner.schema import request

EPISODE_GAP_S = 1.0
BAG_VERSION = 9
_NS = 1_000_000_000


@request
class ExportRequest:
    run: Path
    out: Path

    OPTIONS: ClassVar[dict[str, str]] = {"run": "RUN"}

    def __post_init__(self) -> None:
        require_run_dir(self.run)


@dataclass
class ExportSummary:
    out: Path
    episodes: list[dict] = field(default_factory=list)  # episode, file, task, offset_s
    messages: int = 0
    duration_s: float = 0.0
    already: bool = False  # `out` held this export of the same episode files: nothing was written


def _time(ns: int) -> Any:
    return tsm.typestore().types["builtin_interfaces/msg/Time"](sec=ns // _NS, nanosec=ns % _NS)


def _shift_stamps(msg: Any, offset_ns: int) -> None:
    """Move every header stamp of a message (and of a TFMessage's transforms) by offset_ns."""
    headers = [msg.header] if hasattr(msg, "header") else []
    headers += [t.header for t in getattr(msg, "transforms", [])]
    for h in headers:
        h.stamp = _time(h.stamp.sec * _NS + h.stamp.nanosec + offset_ns)


def _episode_messages(path: Path):
    """(log_time_ns, topic, message) of one episode file in log-time order; damage is a UserError."""
    try:
        read_episode_metadata(path)  # an episode of this schema version, not just any MCAP
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                if channel.topic not in TOPIC_TYPES:
                    continue
                msg = tsm.typestore().deserialize_cdr(message.data, schema.name)
                yield message.log_time, channel.topic, msg
    except EpisodeFileError as e:
        raise UserError(str(e)) from None
    except UserError:
        raise
    except Exception as e:  # mcap raises many unrelated types on damaged files
        raise UserError(f"{path}: cannot read its messages ({type(e).__name__}: {' '.join(str(e).split())}); "
                        "check it with the episode doctor or re-record it") from None


def _write_bag(bag_dir: Path, run: Path, files: list[tuple[int, Path, str]], summary: ExportSummary,
               progress: Reporter) -> None:
    store = tsm.typestore()
    with Writer(bag_dir, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {topic: w.add_connection(topic, typ, typestore=store) for topic, typ in TOPIC_TYPES.items()}
        progress.start("export", len(files))
        offset_ns = 0
        for number, path, sha in files:
            last_ns = 0
            for log_ns, topic, msg in _episode_messages(path):
                _shift_stamps(msg, offset_ns)
                w.write(conns[topic], log_ns + offset_ns, bytes(store.serialize_cdr(msg, TOPIC_TYPES[topic])))
                summary.messages += 1
                last_ns = max(last_ns, log_ns)
            task = read_episode_metadata(path).get("task")
            summary.episodes.append({"episode": number, "file": str(path), "sha256": sha, "task": task,
                                     "offset_s": offset_ns / _NS})
            summary.duration_s = (offset_ns + last_ns) / _NS
            offset_ns += last_ns + round(EPISODE_GAP_S * _NS)
            progress.advance(f"{summary.messages} messages")
        w.set_custom_data(CUSTOM_DATA_KEY, json.dumps({
            "schema_version": SCHEMA_VERSION, "run": str(run.resolve()), "episodes": summary.episodes,
        }))


def finished_export(out: Path, run: Path, files: list[tuple[int, Path, str]]) -> ExportSummary | None:
    """The summary of `out` when it is a complete export of exactly these episode files of `run` (an
    export whose end a Ctrl-C cut off), else None."""
    found = read_export_record(out)
    if found is None:
        return None
    info, recorded = found
    same = (recorded["run"] == str(run.resolve())
            and [(e["episode"], e["sha256"]) for e in recorded["episodes"]] == [(n, sha) for n, _, sha in files]
            and all((out / f["path"]).is_file() for f in info["files"]))
    if not same:
        return None
    return ExportSummary(out, recorded["episodes"], info["message_count"], info["duration"]["nanoseconds"] / _NS,
                         already=True)


def export_run(req: ExportRequest, *, progress: Reporter = SILENT) -> ExportSummary:
    out = Path(req.out)
    # each file's sha256: the manifest's (checked against the file), else computed once here
    files = [(n, path, sha or sha256_file(path)) for n, path, sha in listed_episodes(Path(req.run))]
    if not files:
        raise UserError(f"{req.run} holds no episodes (no manifest.jsonl entries, no {EPISODES}/*.mcap)")
    if out.exists():
        done = finished_export(out, Path(req.run), files)
        if done is None:
            raise UserError(f"{out} already exists; export-bag never overwrites, choose a new --out")
        return done
    summary = ExportSummary(out)
    # The bag's .mcap is named after its folder, so the hidden parent gets the temporary name.
    with atomic.staged_dir(out, "exporting") as staging:
        _write_bag(staging / out.name, Path(req.run), files, summary, progress)
        atomic.fsync_tree(staging / out.name)  # rosbags' writer does not fsync
        os.rename(staging / out.name, out)
    atomic.fsync_dir(out.parent)
    return summary
