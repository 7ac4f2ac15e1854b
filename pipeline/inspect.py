"""`pipe inspect`: what a run (or one episode file) holds, summarised into rows.

Per skill: transitions; per skill and model: mean and max deviation, from the episode files
themselves (read_episode), so the numbers are those later stages will train on. Files that
cannot be read are listed, not raised, when summarising a run; a single unreadable file is a
one-line EpisodeFileError.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.runs.format import Episode, EpisodeFileError, dumps
from pipeline.runs.reader import read_episode, read_frames
from pipeline.runs.manifest import MANIFEST, parse_manifest
from pipeline.runs.kinds import require_run_dir
from pipeline.runs.run_dir import (
    EPISODE_SUFFIX, RUN_INFO, check_run_info_if_present, files_on_disk, unlisted_files,
)
from planner.errors import UserError
from planner.constants import TASKS
from planner.deviation import contact_deviation, contact_mismatches
from planner.deviation import wrong as judge_wrong

# Wall-clock measurements: they differ between any two runs of the same episode.
TIMING_KEYS = frozenset(
    {"compute_time_s", "time_in_model_s", "time_in_precondition_s", "planning_time_s", "wall_time_s"}
)


@dataclass(frozen=True)
class DeviationRow:
    skill: str
    model: str
    n: int
    mean_deviation: float
    max_deviation: float
    mean_compute_s: float  # per prediction, during collection
    mean_contact_deviation: float = 0.0  # planner.deviation.contact_deviation
    contact_mismatch_rate: float = 0.0  # share of predictions with a rod on the wrong support
    wrong_rate: float = 0.0  # share the judge calls wrong (planner.deviation.wrong)


@dataclass(frozen=True)
class UnreadableFile:
    file: str
    error: str


@dataclass
class InspectReport:
    path: str
    kind: str  # 'run' | 'file'
    episodes: int = 0  # readable episode files
    plan_found: int = 0
    goal_reached: int = 0
    transitions_per_skill: dict[str, int] = field(default_factory=dict)
    deviations: list[DeviationRow] = field(default_factory=list)
    unreadable: list[UnreadableFile] = field(default_factory=list)
    # where a run's manifest and its files disagree (an interrupted collection, a hand edit): what
    # augment, view and export-bag would refuse; `pipe doctor` says more
    manifest_problems: list[str] = field(default_factory=list)

    @property
    def transitions(self) -> int:
        return sum(self.transitions_per_skill.values())

    @property
    def goal_rate(self) -> float | None:
        return self.goal_reached / self.episodes if self.episodes else None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(transitions=self.transitions, goal_reached_rate=self.goal_rate)
        return d


# --------------------------------------------------------------------------- locating episodes


def _resolve(path: Path) -> tuple[str, list[Path]]:
    if not path.exists():
        raise UserError(f"{path} does not exist; give a run directory (pipe collect --out) or an .mcap file")
    if path.is_dir():
        check_run_info_if_present(require_run_dir(path))
        return "run", files_on_disk(path)
    if path.suffix != EPISODE_SUFFIX:
        raise UserError(f"{path} is neither a run directory nor an {EPISODE_SUFFIX} episode file")
    return "file", [path]


# --------------------------------------------------------------------------- summarising


@dataclass
class _Acc:
    deviations: list[float] = field(default_factory=list)
    compute: list[float] = field(default_factory=list)
    contact: list[float] = field(default_factory=list)
    mismatch: list[bool] = field(default_factory=list)
    wrong: list[bool] = field(default_factory=list)


def _add_episode(report: InspectReport, acc: dict[tuple[str, str], _Acc], ep: Episode) -> None:
    report.episodes += 1
    report.plan_found += bool(ep.plan.plan_found)
    report.goal_reached += bool(ep.metadata.get("goal_reached"))
    for tr in ep.transitions:
        report.transitions_per_skill[tr.skill] = report.transitions_per_skill.get(tr.skill, 0) + 1
        task = ep.metadata.get("task")
        for p in tr.predictions:
            a = acc[(tr.skill, p.model)]
            a.deviations.append(p.deviation)
            a.compute.append(p.compute_time_s)
            if task in TASKS:
                a.contact.append(float(contact_deviation(p.predicted, tr.state_after, task)))
                a.mismatch.append(bool(contact_mismatches(p.predicted, tr.state_after, task)))
                a.wrong.append(bool(judge_wrong(p.predicted, tr.state_after, task, tr.skill)))


def _mean(values: list) -> float:
    return float(np.mean(values)) if values else 0.0


def _rows(acc: dict[tuple[str, str], _Acc]) -> list[DeviationRow]:
    return [
        DeviationRow(skill, model, len(a.deviations), float(np.mean(a.deviations)), float(np.max(a.deviations)),
                     float(np.mean(a.compute)), _mean(a.contact), _mean(a.mismatch), _mean(a.wrong))
        for (skill, model), a in sorted(acc.items())
    ]


def inspect_path(path: Path | str) -> InspectReport:
    """Summarise a run directory or one episode file.

    Raises UserError for a path that is neither, and EpisodeFileError for a single file that
    cannot be read; a run's unreadable files go into `unreadable` instead.
    """
    path = Path(path)
    kind, files = _resolve(path)
    report = InspectReport(path=str(path), kind=kind)
    acc: dict[tuple[str, str], _Acc] = defaultdict(_Acc)
    for f in files:
        try:
            ep = read_episode(f)
        except EpisodeFileError as e:
            if kind == "file":
                raise
            report.unreadable.append(UnreadableFile(str(f.relative_to(path)), _strip_path(str(e), f)))
            continue
        _add_episode(report, acc, ep)
    report.transitions_per_skill = dict(sorted(report.transitions_per_skill.items()))
    report.deviations = _rows(acc)
    if kind == "run":
        report.manifest_problems = _manifest_problems(path)
    return report


def _manifest_problems(run: Path) -> list[str]:
    if not (run / MANIFEST).exists() and not (run / RUN_INFO).exists():
        return []  # a bare folder of episode files: nothing to agree with
    manifest = parse_manifest(run)
    unlisted = unlisted_files(run, manifest.entries)
    missing = {e["file"] for e in manifest.entries if not (run / e["file"]).is_file()}
    problems = [p.message for p in manifest.problems]
    if unlisted:
        problems.append(f"{len(unlisted)} episode file(s) not in {MANIFEST}")
    if missing:
        problems.append(f"{len(missing)} file(s) listed in {MANIFEST} but missing")
    return problems


def _strip_path(message: str, f: Path) -> str:
    """Errors start with the file's path; the table already names the file."""
    prefix = f"{f}: "
    return message[len(prefix):] if message.startswith(prefix) else message


# --------------------------------------------------------------------------- fingerprints


def _without_timing(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timing(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, (list, tuple)):
        return [_without_timing(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def episode_content(path: Path | str) -> dict[str, Any]:
    """An episode's content without wall-clock fields: equal for two runs of the same episode."""
    ep = read_episode(Path(path))
    frames = read_frames(Path(path))
    return _without_timing({
        "metadata": ep.metadata,
        "n_frames": ep.n_frames,
        "transitions": [asdict(t) for t in ep.transitions],
        "plan": asdict(ep.plan),
        "frames": [asdict(f) for f in frames],
    })


def episode_fingerprint(path: Path | str) -> str:
    """sha256 of `episode_content`: compares episodes apart from their timing (floats exactly)."""
    text = dumps(episode_content(path))
    return hashlib.sha256(text.encode()).hexdigest()
