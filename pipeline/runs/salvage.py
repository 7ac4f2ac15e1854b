"""Salvage of a truncated or unfinished episode file: its readable prefix, copied into a new file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, DataEnd, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from pipeline.atomic import atomic_output
from pipeline.runs.format import LIBRARY, RECORD_SIZE_LIMIT, SALVAGE_METADATA_NAME, EpisodeFileError
from pipeline.runs.reader import check_nonempty, describe_error, file_errors
from pipeline.runs.writer import new_writer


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
    check_nonempty(src)
    with file_errors(src, "open for salvage"):
        f = open(src, "rb")  # noqa: SIM115 (closed below; the with-block only converts the error)
    with f, atomic_output(dst) as out:
        copier: _Copier | None = None
        stopped_by = "end of data"
        try:
            for record in StreamReader(f, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT).records:
                if isinstance(record, Header):
                    library = f"{LIBRARY} salvage of {record.library}"
                    copier = _Copier(new_writer(out, profile=record.profile, library=library))
                elif isinstance(record, DataEnd):
                    break  # the summary after this only repeats what was copied
                elif copier is not None:
                    copier.copy(record)
        except Exception as exc:  # the damage: everything before it is kept
            stopped_by = describe_error(exc)
        if copier is None:
            raise EpisodeFileError(f"{src}: nothing to salvage ({stopped_by})")
        copier.writer.add_metadata(
            SALVAGE_METADATA_NAME,
            {"source": src.name, "messages": str(copier.messages), "stopped_by": stopped_by},
        )
        copier.writer.finish()
    return copier.messages

