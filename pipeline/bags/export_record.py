"""The record `pipe export-bag` leaves in a rosbag2 folder's metadata.yaml (custom data `mde_pipeline`):
the run, and each episode's file, sha256 and time offset. A rerun of the export reads it (is the folder
already this export?), and so does `pipe import-bag` (which episode files a re-imported bag holds, so
that augment never takes a recording twice)."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.runs.schemas import BagInfo, ExportRecord, validate
from planner.errors import UserError

CUSTOM_DATA_KEY = "mde_pipeline"
METADATA_FILE = "metadata.yaml"  # the rosbag2 format's own record of a folder, written last


def read_export_record(folder: Path) -> tuple[dict, dict] | None:
    """(the folder's rosbag2 bag information, the exporter's record), each checked against its schema;
    None when the folder is not a bag or holds no record of this exporter. A record that is there but
    damaged is refused (one line): it is what keeps a re-imported export's episodes from being used twice."""
    from ruamel.yaml import YAML  # rosbags' own YAML library

    path = Path(folder) / METADATA_FILE
    try:
        info = YAML(typ="safe").load(path.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        text = info["custom_data"][CUSTOM_DATA_KEY]
    except Exception:  # no such file, not YAML, not a bag, no record: not an export of this project
        return None
    fix = "export the run again with `pipe export-bag` into a new folder"
    try:
        record = json.loads(text)
    except (TypeError, ValueError, RecursionError):
        raise UserError(f"{path}: the {CUSTOM_DATA_KEY} record is not valid JSON; {fix}") from None
    validate(ExportRecord, record, path, fix)
    validate(BagInfo, info, path, fix)
    return info, record


def exported_episode_digests(folder: Path) -> tuple[str, ...]:
    """The sha256 of each episode file an exported folder holds; none for any other recording."""
    found = read_export_record(folder) if Path(folder).is_dir() else None
    return tuple(e["sha256"] for e in found[1]["episodes"]) if found else ()
