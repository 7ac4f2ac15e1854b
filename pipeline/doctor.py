"""`pipe doctor`: run-level checks of a collection run, and repair of truncated episode files.

Checks: run.json present with this schema version; manifest lines parse; every manifest entry's
file exists, has the recorded sha256 and agrees with its own metadata; check_episode's issues per
file (summary, CRCs, schema version, NaNs, topics, /tf rate); files on disk that the manifest
does not list. Errors make the run unusable as it is; warnings do not.

Repair salvages the readable prefix of a truncated (or unfinished) listed file. The steps are
ordered so a crash at any point leaves a run that `pipe collect` can resume without losing the
original bytes: salvage into broken/, move the original aside, move the salvage into place, then
rewrite the manifest (atomically, other lines byte-for-byte unchanged).
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pipeline import atomic
from pipeline.runs.checker import check_episode
from pipeline.runs.format import EpisodeFileError
from pipeline.runs.reader import read_episode, read_episode_metadata
from pipeline.runs.salvage import salvage_episode
from planner.digest import sha256_file
from pipeline.runs.manifest import EPISODES, MANIFEST, disagreements, parse_manifest, read_manifest
from pipeline.runs.kinds import require_run_dir
from pipeline.runs.run_dir import (
    BROKEN, RUN_INFO, RunVersionError, free_name, read_run_info, unlisted_files,
)
from pipeline.sole_writer import sole_writer
from planner.errors import UserError

REPAIRABLE = ("truncated", "no-summary")  # check_episode codes that salvage_episode can fix
ORIG_SUFFIX = ".orig"
SALVAGE_SUFFIX = ".salvaged"


@dataclass(frozen=True)
class Finding:
    severity: str  # 'error' | 'warning'
    code: str
    file: str  # relative to the run directory; '' for the run itself
    message: str


@dataclass(frozen=True)
class Repair:
    file: str
    moved_to: str  # where the original now lies
    messages: int  # messages saved
    n_transitions: int


@dataclass
class DoctorReport:
    run_dir: str
    files_checked: int = 0
    findings: list[Finding] = field(default_factory=list)
    repairs: list[Repair] = field(default_factory=list)
    repair_failures: list[Finding] = field(default_factory=list)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "ok": self.ok, "errors": len(self.errors), "warnings": len(self.warnings)}


def _error(code: str, file: str, message: str) -> Finding:
    return Finding("error", code, file, message)


def _warning(code: str, file: str, message: str) -> Finding:
    return Finding("warning", code, file, message)


# --------------------------------------------------------------------------- checks


def _check_run_info(run_dir: Path) -> tuple[list[Finding], str | None]:
    """run.json's findings, and the run's task when its schema accepts the file (the task the
    manifest's lines are checked against)."""
    if not (run_dir / RUN_INFO).is_file():
        return [_error("no-run-info", RUN_INFO, "missing: not written by `pipe collect`, or damaged")], None
    try:
        return [], read_run_info(run_dir, "restore it or collect into a new run directory")["task"]
    except RunVersionError as e:
        return [_error("schema-version", RUN_INFO, str(e))], None
    except UserError as e:  # not JSON, not an object, or a field its schema refuses
        return [_error("run-info", RUN_INFO, str(e))], None


def _agreement(entry: dict, run_info_task: str | None, path: Path) -> list[Finding]:
    rel = entry["file"]
    try:
        md = read_episode_metadata(path)
    except EpisodeFileError:
        return []  # check_episode has already said why
    diffs = disagreements(entry, md)
    out = [_error("manifest-mismatch", rel, "; ".join(diffs))] if diffs else []
    if run_info_task is not None and entry["task"] != run_info_task:
        out.append(_error("manifest-mismatch", rel, f"task {entry['task']!r}, the run is {run_info_task!r}"))
    return out


def _check_entry(run_dir: Path, entry: dict, task: str | None) -> list[Finding]:
    rel = entry["file"]
    path = run_dir / rel
    if path.is_symlink():
        return [_error("symlink", rel, "a symbolic link, not a file of the run (never followed); replace it "
                       "with the file itself, or delete it and rerun `pipe collect` to re-collect it")]
    if not path.is_file():
        return [_error("missing", rel, "listed in the manifest but not on disk; rerun `pipe collect` to "
                       "re-collect it")]
    findings = [Finding(i.severity, i.code, rel, i.message) for i in check_episode(path)]
    if any(f.severity == "error" for f in findings):
        return findings  # a damaged file's sha256 differs too; saying so adds nothing
    if sha256_file(path) != entry["sha256"]:
        findings.append(_error("sha256", rel, "sha256 differs from the manifest (the file changed after "
                               "collection); rerun `pipe collect` to re-collect it"))
    return findings + _agreement(entry, task, path)


def diagnose(run_dir: Path | str) -> DoctorReport:
    """Every problem of a run directory; raises UserError only when it is not a run at all."""
    run_dir = Path(run_dir)
    require_run_dir(run_dir)
    report = DoctorReport(run_dir=str(run_dir))
    run_info_findings, task = _check_run_info(run_dir)
    report.findings += run_info_findings
    if (run_dir / MANIFEST).is_file():
        manifest = parse_manifest(run_dir)
        entries = manifest.entries
        bad_lines = sum(p.cut for p in manifest.problems)
        for p in manifest.problems:
            if not p.cut:  # the ManifestLine schema refused it: augment would refuse the run
                report.findings.append(_error("manifest-entry", MANIFEST, p.message))
    else:
        report.findings.append(_warning("no-manifest", MANIFEST, "missing: no episode has finished yet"))
        entries, bad_lines = [], 0
    if bad_lines:
        # an error, as augment refuses the run: the episode of a cut line would be lost without a word
        report.findings.append(_error("manifest-lines", MANIFEST, f"{bad_lines} lines do not parse (a crash "
                                      "can cut the last one; rerun `pipe collect` with the same settings)"))
    listed: set[str] = set()
    for entry in entries:
        rel = entry["file"]
        if rel in listed:
            report.findings.append(_error("duplicate", rel, "listed more than once (augment refuses this); "
                                          "rerun `pipe collect` with the same settings to rewrite the manifest"))
            continue
        listed.add(rel)
        report.files_checked += 1
        report.findings += _check_entry(run_dir, entry, task)
    for path in unlisted_files(run_dir, entries):
        report.findings.append(_error("unlisted", path.relative_to(run_dir).as_posix(), "on disk but not in the "
                                      "manifest, so augment refuses the run (an interrupted collection? rerun `pipe "
                                      "collect` with the same settings: it lists the file again when it is the "
                                      "episode the run collects under its name, else moves it to broken/ and "
                                      "collects the episode again)"))
    for tmp in sorted((run_dir / EPISODES).glob(f"*{atomic.TMP_SUFFIX}")):
        report.findings.append(_warning("temporary", tmp.relative_to(run_dir).as_posix(),
                                        "left by an interrupted write; the next `pipe collect` (or `pipe import-bag "
                                        "--append`) into the run removes it"))
    return report


# --------------------------------------------------------------------------- repair


def _rewrite_manifest(run_dir: Path, updates: dict[str, dict]) -> None:
    """Replace the lines of the repaired files; every other line (even an unparsable one) stays as is."""
    path = run_dir / MANIFEST
    done: set[str] = set()
    out = []
    for line in path.read_text(encoding="utf-8", errors="surrogateescape").splitlines():
        try:
            entry = json.loads(line)
        except (ValueError, RecursionError):
            entry = None
        rel = entry.get("file") if isinstance(entry, dict) else None
        if rel in updates and rel not in done:
            out.append(json.dumps(updates[rel]))
            done.add(rel)
        else:
            out.append(line)
    text = "".join(x + "\n" for x in out)
    atomic.write_bytes(path, text.encode("utf-8", errors="surrogateescape"))


def _salvage_one(run_dir: Path, entry: dict) -> tuple[Repair, dict]:
    rel = entry["file"]
    path = run_dir / rel
    broken = run_dir / BROKEN
    made_broken = not broken.exists()
    broken.mkdir(exist_ok=True)
    salvaged = broken / (path.name + SALVAGE_SUFFIX)
    try:  # until the first move, a failure leaves the run as it was
        messages = salvage_episode(path, salvaged)
        ep = read_episode(salvaged)
    except (EpisodeFileError, OSError):
        salvaged.unlink(missing_ok=True)
        if made_broken:
            with contextlib.suppress(OSError):
                broken.rmdir()
        raise
    orig = free_name(broken / (path.name + ORIG_SUFFIX))
    os.replace(path, orig)
    os.replace(salvaged, path)
    atomic.fsync_dir(broken)
    atomic.fsync_dir(path.parent)
    new_entry = {**entry, "sha256": sha256_file(path), "n_transitions": len(ep.transitions),
                 "skills": [t.skill for t in ep.transitions], "salvaged": True,
                 "salvaged_from": orig.relative_to(run_dir).as_posix()}
    repair = Repair(rel, orig.relative_to(run_dir).as_posix(), messages, len(ep.transitions))
    return repair, new_entry


def repair(run_dir: Path | str) -> DoctorReport:
    """Salvage every listed file with a truncated/no-summary error, then diagnose again."""
    run_dir = Path(run_dir)
    require_run_dir(run_dir)
    if not atomic.writable(run_dir):  # a run on a read-only share
        raise UserError(f"{run_dir} is not writable: --repair moves each damaged file to its broken/ and rewrites "
                        "its manifest; copy the run to a writable folder and repair the copy, or run without --repair")
    with sole_writer(run_dir):  # not while a collection or an import writes the run
        return _repair(run_dir)


def _repair(run_dir: Path) -> DoctorReport:
    before = diagnose(run_dir)
    targets = {f.file for f in before.errors if f.code in REPAIRABLE}
    entries = read_manifest(run_dir)[0] if targets else []
    repairs, failures, updates = [], [], {}
    for entry in entries:
        rel = entry["file"]
        if rel not in targets or rel in updates:
            continue
        try:
            rep, new_entry = _salvage_one(run_dir, entry)
        except EpisodeFileError as e:
            why = " ".join(str(e).split()).split(": ", 1)[-1]  # drop the scratch file's path
            failures.append(_error("repair-failed", rel, f"nothing usable to salvage ({why}); rerun `pipe collect` "
                                   "with the same settings to re-collect it"))
            continue
        except OSError as e:  # the disk, not the file: it stays as it was, and so does the manifest
            where = f": {e.filename}" if e.filename else ""
            failures.append(_error("repair-failed", rel, f"the disk refused it ({e.strerror or e}{where}); free the "
                                   "disk or fix the folder, and repair again"))
            continue
        repairs.append(rep)
        updates[rel] = new_entry
        # The manifest after each file: a crash later leaves the earlier repairs recorded.
        _rewrite_manifest(run_dir, {rel: new_entry})
    after = diagnose(run_dir)
    after.repairs, after.repair_failures = repairs, failures
    return after
