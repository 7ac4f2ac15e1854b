"""Reading collected runs as the augment stage's input: every episode's transitions, by episode."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from pipeline.augment.source import DatasetError, EpisodeTransitions
from pipeline.collect.episode_io import read_episode
from pipeline.collect.manifest import read_manifest


def episode_id(run_dir: Path, entry: dict) -> str:
    """A stable id: the run's directory name and the episode's index."""
    return f"{Path(run_dir).resolve().name}/episode_{int(entry['episode']):06d}"


def load_runs(run_dirs: Sequence[Path], on_episode: Callable[[], None] | None = None) -> list[EpisodeTransitions]:
    """Every manifest episode of every run; a missing or empty run is a user error."""
    out: list[EpisodeTransitions] = []
    seen: dict[str, Path] = {}
    for run in run_dirs:
        run = Path(run)
        if not run.is_dir():
            raise DatasetError(f"run directory {run} does not exist; give directories written by `pipe collect`")
        entries, _ = read_manifest(run)
        if not entries:
            raise DatasetError(f"run {run} has no finished episodes (empty or missing manifest.jsonl); "
                               f"collect into it first")
        for e in sorted(entries, key=lambda e: e["episode"]):
            eid = episode_id(run, e)
            if eid in seen:
                raise DatasetError(f"two runs are both named {run.resolve().name!r} ({seen[eid]} and {run}); "
                                   f"rename one so episode ids stay unique")
            seen[eid] = run
            ep = read_episode(run / e["file"])
            out.append(EpisodeTransitions(eid, str(ep.metadata.get("task", e["task"])), ep.transitions))
            if on_episode:
                on_episode()
    return out


def count_episodes(run_dirs: Sequence[Path]) -> int:
    return sum(len(read_manifest(Path(r))[0]) for r in run_dirs if Path(r).is_dir())
