"""`pipe doctor`'s look inside one episode file: every problem found, never an exception."""

from __future__ import annotations

import contextlib
import json
from collections import Counter
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding

from pipeline.runs.codec import transition_from_msg
from pipeline.runs.content import transition_problems
from pipeline.runs.format import (
    METADATA_NAME, PROFILE, RECORD_SIZE_LIMIT, SALVAGE_METADATA_NAME, TF_MIN_RATE_HZ, TOPIC_PLAN, TOPIC_TF,
    TOPIC_TRANSITION, TOPIC_TYPES, EpisodeFileError, EpisodeVersionError, checked_metadata, one_line,
)
from pipeline.runs.reader import decode_message, describe_error, error_advice, seeking_reader
from planner.records import Transition

_RATE_TOL_S = 1e-6  # float jitter in sampled stamps


@dataclass(frozen=True)
class Issue:
    severity: str  # 'error' | 'warning'
    code: str
    message: str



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


def _checkheader_msg(path: Path) -> list[Issue]:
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
        return [_error("not-mcap", f"no valid MCAP header: {describe_error(exc)}")]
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
            summary = seeking_reader(f).get_summary()
    except Exception as exc:
        n = _readable_messages(path)
        return [
            _error(
                "truncated", f"no readable summary: {describe_error(exc)}; " + (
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
            records = {m.name: dict(m.metadata) for m in seeking_reader(f).iter_metadata()}
    except Exception as exc:
        return [_error("metadata", f"metadata unreadable: {describe_error(exc)}")], None, False
    salvaged = SALVAGE_METADATA_NAME in records
    if METADATA_NAME not in records:
        return [_error("no-metadata", f"no `{METADATA_NAME}` metadata record")], None, salvaged
    try:
        metadata = checked_metadata(path, records[METADATA_NAME])
    except EpisodeFileError as exc:
        code = "schema-version" if isinstance(exc, EpisodeVersionError) else "metadata"
        return [_error(code, str(exc).removeprefix(f"{path}: "))], None, salvaged
    issues = [] if "state_layout" in metadata else [_warning("metadata", "metadata has no state_layout")]
    return issues, metadata, salvaged


def _scan_messages(path: Path) -> tuple[list[Issue], _Scan]:
    """Read and decode every message with CRC checks on (chunk CRCs, then the data-section CRC)."""
    scan = _Scan()
    try:
        with open(path, "rb") as f:
            for schema, channel, message in seeking_reader(f, validate_crcs=True).iter_messages(
                log_time_order=False
            ):
                scan.counts[channel.topic] += 1
                _scan_one(path, scan, schema, channel, message)
        with open(path, "rb") as f:
            for _record in StreamReader(f, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT).records:
                pass
    except Exception as exc:
        return [_error("corrupt", f"reading messages failed: {describe_error(exc)}; {error_advice(exc)}")], scan
    issues = []
    if scan.decode_errors:
        first = scan.decode_errors[0]
        issues.append(
            _error("decode", f"{len(scan.decode_errors)} messages do not deserialise (first: {first})")
        )
    return issues, scan


def _scan_one(path: Path, scan: _Scan, schema: Schema | None, channel: Channel, message: Message) -> None:
    try:
        msg = decode_message(path, schema, channel, message.data)
        if channel.topic == TOPIC_TF:
            scan.tf_times.append(message.log_time * 1e-9)
        elif channel.topic == TOPIC_TRANSITION:
            scan.transitions.append(transition_from_msg(msg))
        elif channel.topic == TOPIC_PLAN:
            json.loads(msg.stats_json or "{}")
    except Exception as exc:
        scan.decode_errors.append(f"{channel.topic} at {message.log_time} ns: {describe_error(exc)}")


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
        else:  # what augment needs (pipeline/runs/content.py): doctor ok means augment accepts it
            issues += [_error("content", f"transition {tr.index}: {p}") for p in transition_problems(tr)]
    repeated = sorted(i for i, c in Counter(t.index for t in scan.transitions).items() if c > 1)
    if repeated:
        issues.append(_error("transition-index", f"transition index {repeated[0]} appears twice; augment refuses it"))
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
        return [_error("internal", f"the check itself failed: {type(exc).__name__}: {one_line(str(exc))}")]


def _check_all(path: Path) -> list[Issue]:
    issues = _checkheader_msg(path)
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


