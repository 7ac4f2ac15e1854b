"""The run directory's manifest (one JSON line per finished episode) and its identity file."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import atomic
from pipeline.collect.episode_io import EpisodeFileError, read_episode_metadata, sha256_file
from planner.constants import SCHEMA_VERSION
from planner.errors import UserError

MANIFEST = "manifest.jsonl"
RUN_INFO = "run.json"
EPISODES = "episodes"
BROKEN = "broken"
REQUIRED_KEYS = {"episode": int, "file": str, "task": str, "seed": int, "planner": str, "n_transitions": int,
                 "plan_found": bool, "goal_reached": bool, "sha256": str}


class RunError(UserError):
    """A run directory that cannot be used as asked."""


def read_manifest(run_dir: Path) -> tuple[list[dict], int]:
    """Manifest entries, and how many lines could not be parsed (a crash can cut the last one)."""
    path = Path(run_dir) / MANIFEST
    if not path.exists():
        return [], 0
    entries, bad = [], 0
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(entry, dict) and all(k in entry for k in REQUIRED_KEYS):
            entries.append(entry)
        else:
            bad += 1
    return entries, bad


def well_typed(entry: dict) -> bool:
    return all(isinstance(entry.get(k), t) and not (t is int and isinstance(entry.get(k), bool))
               for k, t in REQUIRED_KEYS.items())


def write_manifest(run_dir: Path, entries: list[dict]) -> None:
    text = "".join(json.dumps(e) + "\n" for e in sorted(entries, key=lambda e: e["episode"]))
    atomic.write_bytes(Path(run_dir) / MANIFEST, text.encode())


def append_entry(run_dir: Path, entry: dict) -> None:
    atomic.append_line(Path(run_dir) / MANIFEST, json.dumps(entry))


def check_run_dir(run_dir: Path) -> None:
    if run_dir.exists() and not run_dir.is_dir():
        raise RunError(f"{run_dir} is a file, not a run directory; choose another --out")


def check_identity(run_dir: Path, identity: dict) -> bool:
    """True when the run is new; raises when it was made with other settings."""
    path = run_dir / RUN_INFO
    if not path.exists():
        if (run_dir / MANIFEST).exists():
            raise RunError(f"{run_dir} has a manifest but no {RUN_INFO}: not a run of this tool; choose another --out")
        return True
    try:
        have = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise RunError(f"{path} is damaged; choose another --out") from None
    if have.get("schema_version") != SCHEMA_VERSION:
        raise RunError(f"{run_dir} has schema version {have.get('schema_version')}, this tool writes "
                       f"{SCHEMA_VERSION}; collect into a new --out")
    diffs = [k for k in identity if have.get(k) != identity[k]]
    if diffs:
        k = diffs[0]
        raise RunError(f"{run_dir} was made with {k}={have.get(k)!r}, not {identity[k]!r}; rerun with the "
                       f"same settings to resume, or choose another --out")
    return False


def write_identity(run_dir: Path, identity: dict) -> None:
    atomic.write_json(run_dir / RUN_INFO, {"schema_version": SCHEMA_VERSION, **identity})


@dataclass
class Verification:
    good: list[dict] = field(default_factory=list)
    broken: list[str] = field(default_factory=list)  # why each broken entry was dropped
    unparsable_lines: int = 0
    removed_tmp: int = 0


def verify_run(run_dir: Path) -> Verification:
    """Check every manifest entry against its file (sha256, readable summary); move broken files
    aside and rewrite the manifest with the good entries only."""
    v = Verification()
    for tmp in (run_dir / EPISODES).glob(f"*{atomic.TMP_SUFFIX}"):
        tmp.unlink()  # an episode that was being written when the run stopped
        v.removed_tmp += 1
    entries, v.unparsable_lines = read_manifest(run_dir)
    seen: set[int] = set()
    for e in entries:
        if not well_typed(e):
            v.broken.append(f"manifest line {json.dumps(e)[:80]}: fields of the wrong type")
            continue
        path = run_dir / e["file"]
        reason = None
        if e["episode"] in seen:
            continue
        if e.get("salvaged"):
            reason = "salvaged prefix of a damaged file; collected again in full"
        elif not path.is_file():
            reason = "file missing"
        elif sha256_file(path) != e["sha256"]:
            reason = "sha256 differs from the manifest"
        else:
            try:
                read_episode_metadata(path)
            except EpisodeFileError as err:
                reason = str(err)
        if reason is None:
            v.good.append(e)
            seen.add(e["episode"])
        else:
            v.broken.append(f"episode {e['episode']}: {reason}")
            if path.is_file():
                (run_dir / BROKEN).mkdir(exist_ok=True)
                shutil.move(str(path), str(run_dir / BROKEN / path.name))
    if v.broken or v.unparsable_lines or len(v.good) != len(entries):
        write_manifest(run_dir, v.good)
    return v
