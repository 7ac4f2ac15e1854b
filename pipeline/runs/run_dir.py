"""One run directory: its identity (run.json), manifest, episode files, and the checks that resume it.

RUN/run.json          what fixes the episodes (task, seed, methods, planner settings); a rerun must agree
RUN/manifest.jsonl    one line per finished episode (pipeline.runs.manifest)
RUN/episodes/         episode_NNNNNN.mcap (pipeline.runs.writer)
RUN/broken/           files that failed verification, moved aside, never deleted
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import atomic
from pipeline.runs.format import EpisodeFileError
from pipeline.runs.manifest import (
    EPISODES, MANIFEST, RunError, append_entry, parse_manifest, require_valid_lines, write_manifest,
)
from pipeline.runs.reader import read_episode_metadata
from pipeline.runs.schemas import RunInfo, episode_file, validate
from planner.constants import SCHEMA_VERSION
from planner.digest import sha256_file

RUN_INFO = "run.json"
BROKEN = "broken"
EPISODE_SUFFIX = ".mcap"


def files_on_disk(run_dir: Path) -> list[Path]:
    """The finished episode files under episodes/, listed or not (temporaries end in .tmp)."""
    return sorted((Path(run_dir) / EPISODES).glob(f"*{EPISODE_SUFFIX}"))


def unlisted_files(run_dir: Path, entries: list[dict]) -> list[Path]:
    """The episode files on disk that none of the manifest `entries` names (a line lost, the manifest gone)."""
    listed = {e["file"] for e in entries}
    return [p for p in files_on_disk(run_dir) if p.relative_to(run_dir).as_posix() not in listed]


def check_all_listed(run_dir: Path, entries: list[dict]) -> None:
    """Refuse a run with an episode file its manifest does not list: a reader of its listed episodes
    would leave that one out unsaid."""
    unlisted = unlisted_files(run_dir, entries)
    if unlisted:
        raise RunError(f"{unlisted[0]} is on disk but not in {Path(run_dir) / MANIFEST} (an interrupted "
                       f"collection?); rerun `pipe collect` with the same settings to record it, or move the file "
                       f"out of the run")


def check_run_info_if_present(run_dir: Path) -> None:
    """A run.json, when the run has one, checked against its schema (this tool's version among it);
    readers that also take a bare folder of episode files (inspect, view, export-bag) call it."""
    if (Path(run_dir) / RUN_INFO).exists():
        read_run_info(run_dir, "`pipe doctor RUN` lists its problems")


def listed_episodes(run_dir: Path) -> list[tuple[int, Path, str | None]]:
    """(episode number, file, its sha256) of a run, in order: from its manifest (the first line of a
    number counts; the sha256 checked against the file), or every episodes/*.mcap when it has none (no
    sha256 known). A run whose run.json or manifest is damaged, whose listed file is missing or differs
    from its line's sha256, or that holds a file its manifest does not list, is refused (`pipe doctor`
    says more)."""
    run_dir = Path(run_dir)
    check_run_info_if_present(run_dir)
    manifest = parse_manifest(run_dir)
    if manifest.problems:
        raise RunError(manifest.problems[0].message)
    if not manifest.entries:
        return [(i, path, None) for i, path in enumerate(files_on_disk(run_dir))]
    check_all_listed(run_dir, manifest.entries)
    seen: dict[int, tuple[Path, str]] = {}
    for e in sorted(manifest.entries, key=lambda e: int(e["episode"])):
        seen.setdefault(int(e["episode"]), (run_dir / e["file"], e["sha256"]))
    for path, sha in seen.values():
        if not path.is_file():
            raise RunError(f"{path} is listed in {run_dir / MANIFEST} but missing; run `pipe collect` to repair the run")
        if sha256_file(path) != sha:
            raise RunError(f"{path} differs from its line in {run_dir / MANIFEST} (sha256): changed after it was "
                           f"written; `pipe doctor {run_dir}` lists the run's problems")
    return [(i, path, sha) for i, (path, sha) in sorted(seen.items())]


class RunVersionError(RunError):
    """A run.json of another schema version (or of none)."""


def read_run_info(run_dir: Path, fix: str) -> dict:
    """run.json checked against the RunInfo schema; a missing, damaged or wrong file is a RunError."""
    path = Path(run_dir) / RUN_INFO
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunError(f"{path} not found: not a run written by `pipe collect`; {fix}") from None
    except (OSError, ValueError, RecursionError) as e:  # JSONDecodeError, UnicodeDecodeError: ValueErrors
        raise RunError(f"{path} is damaged ({type(e).__name__}); {fix}") from None
    validate(RunInfo, info, path, fix, version_error=RunVersionError)
    return info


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
    have = read_run_info(run_dir, "choose another --out")  # this tool's schema version among the checks
    diffs = [k for k in identity if have.get(k) != identity[k]]
    if diffs:
        k = diffs[0]
        raise RunError(f"{run_dir} was made with {k}={have.get(k)!r}, not {identity[k]!r}; rerun with the "
                       f"same settings to resume, or choose another --out")
    return False


def write_identity(run_dir: Path, identity: dict) -> None:
    atomic.write_json(run_dir / RUN_INFO, {"schema_version": SCHEMA_VERSION, **identity})


def free_name(path: Path) -> Path:
    """`path`, or `path.1`, `path.2`, ... so nothing moved aside earlier is ever overwritten."""
    candidate, n = path, 0
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}.{n}")
    return candidate


def move_aside(run_dir: Path, path: Path) -> Path:
    """Move a file (or link) of the run into RUN/broken/ under a free name; never deletes."""
    (run_dir / BROKEN).mkdir(exist_ok=True)
    target = free_name(run_dir / BROKEN / path.name)
    shutil.move(str(path), str(target))
    return target


@dataclass
class Verification:
    good: list[dict] = field(default_factory=list)
    broken: list[str] = field(default_factory=list)  # why each broken entry or unlisted file was moved aside
    adopted: list[str] = field(default_factory=list)  # unlisted files taken back into the manifest
    unparsable_lines: int = 0
    removed_tmp: int = 0


def verify_run(run_dir: Path, adopt: Callable[[Path], dict | None] | None = None) -> Verification:
    """Check every manifest entry against its file (sha256, readable summary); move broken files
    aside and rewrite the manifest with the good entries only. An unlisted file that `adopt` gives a
    manifest entry for is listed again; any other goes aside too."""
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
                move_aside(run_dir, path)
    # a file the manifest does not list (its line lost, or the manifest deleted) is adopted when it is
    # the episode the run collects under its name; else it is never overwritten by the episode collected
    # again under its name: it goes to broken/ as well
    for path in unlisted_files(run_dir, v.good):
        rel = path.relative_to(run_dir).as_posix()
        entry = adopt(path) if adopt is not None and not path.is_symlink() else None
        if entry is not None and entry["file"] == rel:
            v.good.append(entry)
            v.adopted.append(rel)
            continue
        moved = move_aside(run_dir, path).relative_to(run_dir).as_posix()
        v.broken.append(f"{rel}: not in the manifest; moved to {moved}")
    if v.broken or v.adopted or v.unparsable_lines or len(v.good) != len(entries):
        write_manifest(run_dir, v.good)
    return v


@dataclass(frozen=True)
class RunDir:
    """A run directory, in the order its writers must touch it: `check` (reads only), `open` (creates,
    writes the identity, verifies what is there), then `append` one manifest line per finished file."""

    path: Path

    def check(self, identity: dict) -> bool:
        """True for a new run; for an existing one, refuses other settings and manifest lines that
        break the schema (no line may lead out of the run) before anything is touched."""
        check_run_dir(self.path)
        if not self.path.exists():
            return True
        new = check_identity(self.path, identity)
        if not new:
            require_valid_lines(self.path)
        return new

    def open(self, identity: dict, new: bool, adopt: Callable[[Path], dict | None] | None = None) -> Verification:
        (self.path / EPISODES).mkdir(parents=True, exist_ok=True)
        if new:
            write_identity(self.path, identity)
        return verify_run(self.path, adopt)

    def append(self, entry: dict) -> None:
        """Record a finished episode; call only once its file is complete under its final name."""
        append_entry(self.path, entry)

    def episode_path(self, index: int) -> Path:
        return self.path / episode_file(index)
