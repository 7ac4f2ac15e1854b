"""The run directory's manifest (one JSON line per finished episode) and its identity file."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError

from pipeline import atomic
from pipeline.collect.episode_io import EpisodeFileError, read_episode_metadata, sha256_file
from pipeline.schemas import EPISODES, ManifestLine, RunInfo, schema_error
from planner.constants import SCHEMA_VERSION
from planner.errors import UserError

MANIFEST = "manifest.jsonl"
RUN_INFO = "run.json"
BROKEN = "broken"
MANIFEST_FIX = "fix or delete that line, then rerun (`pipe doctor RUN` lists every problem)"

__all__ = ["EPISODES", "MANIFEST", "RUN_INFO", "BROKEN", "RunError", "read_manifest", "parse_manifest"]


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
        except json.JSONDecodeError:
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


def episode_path(run_dir: Path, entry: dict) -> Path:
    """The episode file of a valid entry; a symbolic link (which could lead out of the run) is refused."""
    path = Path(run_dir) / entry["file"]
    if path.is_symlink():
        raise RunError(f"{path} is a symbolic link; episode files must be regular files inside the run "
                       f"(replace it with the file itself)")
    return path


def read_run_info(run_dir: Path, fix: str) -> dict:
    """run.json checked against the RunInfo schema; a missing, damaged or wrong file is a RunError."""
    path = Path(run_dir) / RUN_INFO
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunError(f"{path} not found: not a run written by `pipe collect`; {fix}") from None
    except (OSError, ValueError) as e:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise RunError(f"{path} is damaged ({type(e).__name__}); {fix}") from None
    try:
        RunInfo.model_validate(info)
    except ValidationError as e:
        raise schema_error(e, path, fix) from None
    return info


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
    have = read_run_info(run_dir, "choose another --out")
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
    manifest = require_valid_lines(run_dir)  # before anything is touched: no line may lead out of the run
    for tmp in (run_dir / EPISODES).glob(f"*{atomic.TMP_SUFFIX}"):
        tmp.unlink()  # an episode that was being written when the run stopped
        v.removed_tmp += 1
    entries, v.unparsable_lines = manifest.entries, len(manifest.problems)
    seen: set[int] = set()
    for e in entries:
        path = Path(run_dir) / e["file"]
        reason = None
        if e["episode"] in seen:
            continue
        if path.is_symlink():
            reason = "a symbolic link, not a file of the run (the link is moved aside, never followed)"
        elif e.get("salvaged"):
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
            if path.is_symlink() or path.is_file():
                (run_dir / BROKEN).mkdir(exist_ok=True)
                shutil.move(str(path), str(run_dir / BROKEN / path.name))
    if v.broken or v.unparsable_lines or len(v.good) != len(entries):
        write_manifest(run_dir, v.good)
    return v
