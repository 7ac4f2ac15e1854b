"""What `pipe view PATH` shows: PATH resolved to episode files and, for an evaluation, its trials."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pipeline.runs.manifest import EPISODES, MANIFEST
from pipeline.runs.run_dir import EPISODE_SUFFIX, listed_episodes
from pipeline.runs.trials import TRIALS, read_trials
from planner.errors import UserError

@dataclass(frozen=True)
class EpisodeRef:
    label: str  # entity-safe name, e.g. episode_000003
    path: Path


@dataclass
class ViewSource:
    path: Path
    kind: str  # episode | run | eval
    episodes: list[EpisodeRef] = field(default_factory=list)
    trials: list[dict] = field(default_factory=list)

    def default_output(self) -> Path:
        """The .rrd next to PATH: episode_000001.mcap -> episode_000001.rrd, RUN/ -> RUN.rrd."""
        p = self.path.resolve()
        return p.with_suffix(".rrd") if p.is_file() else p.parent / f"{p.name}.rrd"


def _run_episodes(run: Path) -> list[EpisodeRef]:
    return [EpisodeRef(p.stem, p) for _, p, _ in listed_episodes(run)]


def resolve(path: Path) -> ViewSource:
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path} not found; give a run directory, an episode .mcap or an evaluation directory")
    if path.is_file():
        if path.suffix != EPISODE_SUFFIX:
            raise UserError(f"{path} is not an episode file ({EPISODE_SUFFIX}); give a run directory, an episode "
                            f".mcap or an evaluation directory")
        return ViewSource(path, "episode", [EpisodeRef(path.stem, path)])
    has_run = (path / MANIFEST).is_file() or (path / EPISODES).is_dir()
    has_trials = (path / TRIALS).is_file()
    if not has_run and not has_trials:
        raise UserError(f"{path} is neither a run directory ({MANIFEST}, {EPISODES}/), an evaluation directory "
                        f"({TRIALS}) nor an episode .mcap")
    src = ViewSource(path, "eval" if has_trials else "run")
    if has_run:
        src.episodes = _run_episodes(path)
    if has_trials:
        src.trials = read_trials(path)
    if not src.episodes and not src.trials:
        raise UserError(f"{path} holds no episodes and no trials; nothing to show")
    return src
