"""The run's manifest: one JSON line per finished episode, each checked against the ManifestLine schema."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from pipeline import atomic
from pipeline.runs.schemas import EPISODES, ManifestLine, schema_error
from planner.errors import UserError

MANIFEST = "manifest.jsonl"
MANIFEST_FIX = "fix or delete that line, then rerun (`pipe doctor RUN` lists every problem)"

__all__ = ["EPISODES", "MANIFEST", "RunError", "read_manifest", "parse_manifest"]


class RunError(UserError):
    """A run directory that cannot be used as asked."""


@dataclass(frozen=True)
class LineProblem:
    line: int  # 1-based line number in manifest.jsonl
    cut: bool  # not JSON at all: a crash while appending can cut the last line
    message: str  # one line: file, line, field, fix


@dataclass
class Manifest:
    entries: list[dict]  # the lines that ManifestLine accepts, as written
    problems: list[LineProblem]


def parse_manifest(run_dir: Path) -> Manifest:
    """Every line of the manifest checked against the ManifestLine schema (the only place that reads it)."""
    path = Path(run_dir) / MANIFEST
    if not path.exists():
        return Manifest([], [])
    entries, problems = [], []
    for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except (ValueError, RecursionError):  # not JSON, an int of > 4300 digits, or nested too deep to be a line
            problems.append(LineProblem(n, True, f"{path} line {n}: not valid JSON (a crash can cut the last "
                                        f"line); rerun `pipe collect` with the same settings to rewrite it"))
            continue
        try:
            ManifestLine.model_validate(entry)
        except ValidationError as e:
            problems.append(LineProblem(n, False, str(schema_error(e, path, MANIFEST_FIX, n))))
            continue
        entries.append(entry)
    return Manifest(entries, problems)


def read_manifest(run_dir: Path) -> tuple[list[dict], int]:
    """The manifest's valid entries, and how many lines were left out (cut or refused by the schema)."""
    m = parse_manifest(run_dir)
    return m.entries, len(m.problems)


def require_valid_lines(run_dir: Path) -> Manifest:
    """The manifest, refusing any line that parses but breaks the schema (only a cut line is tolerated)."""
    m = parse_manifest(run_dir)
    bad = [p for p in m.problems if not p.cut]
    if bad:
        raise RunError(bad[0].message)
    return m


# Keys of a manifest line that the episode's own metadata also records: they must agree.
AGREEING_KEYS = ("episode", "task", "seed", "planner", "plan_found", "goal_reached", "n_transitions")


def disagreements(entry: dict, metadata: dict) -> list[str]:
    """Where a manifest line and its episode file's metadata differ, "key: manifest X, file Y" each; a
    salvaged file holds fewer transitions than it was collected with, as its line says."""
    keys = [k for k in AGREEING_KEYS if not (k == "n_transitions" and entry.get("salvaged"))]
    return [f"{k}: manifest {entry.get(k)!r}, file {metadata.get(k)!r}" for k in keys
            if k in metadata and metadata[k] != entry.get(k)]


def episode_path(run_dir: Path, entry: dict) -> Path:
    """The episode file of a valid entry; a symbolic link (which could lead out of the run) is refused."""
    path = Path(run_dir) / entry["file"]
    if path.is_symlink():
        raise RunError(f"{path} is a symbolic link; episode files must be regular files inside the run "
                       f"(replace it with the file itself)")
    return path


def write_manifest(run_dir: Path, entries: list[dict]) -> None:
    text = "".join(json.dumps(e) + "\n" for e in sorted(entries, key=lambda e: e["episode"]))
    atomic.write_bytes(Path(run_dir) / MANIFEST, text.encode())


def append_entry(run_dir: Path, entry: dict) -> None:
    atomic.append_line(Path(run_dir) / MANIFEST, json.dumps(entry))
