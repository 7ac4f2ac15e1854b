"""The record `pipe export-bag` leaves in a rosbag2 folder's metadata.yaml (custom data `mde_pipeline`):
the run, and each episode's file, sha256 and time offset. A rerun of the export reads it (is the folder
already this export?), and so does `pipe import-bag` (which episode files a re-imported bag holds, so
that augment never takes a recording twice)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from planner.schema import SHA256_PATTERN

CUSTOM_DATA_KEY = "mde_pipeline"
METADATA_FILE = "metadata.yaml"  # the rosbag2 format's own record of a folder, written last


def read_export_record(folder: Path) -> tuple[dict, dict] | None:
    """(the folder's rosbag2 bag information, the exporter's record), or None when the folder is not
    a bag, holds no record of this exporter, or cannot be read."""
    from ruamel.yaml import YAML  # rosbags' own YAML library

    try:
        text = (Path(folder) / METADATA_FILE).read_text(encoding="utf-8")
        info = YAML(typ="safe").load(text)["rosbag2_bagfile_information"]
        record = json.loads(info["custom_data"][CUSTOM_DATA_KEY])
    except Exception:  # no such file, not YAML, not a bag, no record: not an export of this project
        return None
    return (info, record) if isinstance(info, dict) and isinstance(record, dict) else None


def exported_episode_digests(folder: Path) -> tuple[str, ...]:
    """The sha256 of each episode file an exported folder holds; none for any other recording."""
    found = read_export_record(folder) if Path(folder).is_dir() else None
    episodes = found[1].get("episodes") if found else None
    if not isinstance(episodes, list):
        return ()
    digests = [e.get("sha256") for e in episodes if isinstance(e, dict)]
    return tuple(d for d in digests if isinstance(d, str) and re.fullmatch(SHA256_PATTERN, d))
