"""Reading collected runs as the augment stage's input: every episode's transitions, by episode.

Every run is verified before any episode is read: run.json and each manifest line against their
schemas (pipeline.runs.schemas), one line and one file per episode, each file a regular file inside the
run whose sha256 is the manifest's, and no two episodes with the same content. Anything else is
refused with one line; nothing is skipped silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.augment.source import DatasetError, EpisodeTransitions
from pipeline.runs.reader import read_episode, read_episode_metadata
from planner.digest import sha256_file
from pipeline.reporting import SILENT, Reporter
from pipeline.runs.manifest import MANIFEST, RunError, disagreements, episode_path, parse_manifest
from pipeline.runs.run_dir import check_all_listed, read_run_info
from planner.errors import UserError

FIX = "run `pipe doctor RUN` to see every problem, then rerun `pipe collect` with the same settings"


def episode_id(run_dir: Path, entry: dict) -> str:
    """A stable id: the run's directory name and the episode's index."""
    return f"{Path(run_dir).resolve().name}/episode_{int(entry['episode']):06d}"


def verified_entries(run: Path, contents: dict[str, str]) -> list[dict]:
    """The manifest entries of one run directory, each checked against its file (`contents`: sha256 ->
    where seen)."""
    manifest = parse_manifest(run)
    if manifest.problems:
        raise DatasetError(manifest.problems[0].message)
    if not manifest.entries:
        raise DatasetError(f"run {run} has no finished episodes (empty or missing {MANIFEST}); collect into it first")
    try:
        info = read_run_info(run, FIX)
    except UserError as e:  # RunError, or the schema's one line
        raise DatasetError(str(e)) from None
    seen: set[int] = set()
    for e in manifest.entries:
        if e["episode"] in seen:
            raise DatasetError(f"{run / MANIFEST}: episode {e['episode']} is listed twice; {FIX}")
        seen.add(e["episode"])
        if e["task"] != info["task"]:
            raise DatasetError(f"{run / MANIFEST}: episode {e['episode']} is of task {e['task']}, the run "
                               f"(run.json) of {info['task']}; {FIX}")
        try:
            path = episode_path(run, e)
        except RunError as err:
            raise DatasetError(str(err)) from None
        if not path.is_file():
            raise DatasetError(f"{path} (episode {e['episode']} of the manifest) is missing; {FIX}")
        sha = sha256_file(path)
        if sha != e["sha256"]:
            raise DatasetError(f"{path}: sha256 differs from its manifest line (the file changed after "
                               f"collection); {FIX}")
        if sha in contents:
            raise DatasetError(f"{path} has the same content as {contents[sha]}: an episode may be used once; "
                               f"{FIX}")
        contents[sha] = str(path)
        diffs = disagreements(e, read_episode_metadata(path))  # its summary only: no message is read yet
        if diffs:
            raise DatasetError(f"{path} disagrees with its line in {run / MANIFEST} ({diffs[0]}); {FIX}")
    try:  # every episode of the run is read or refused, none left out unseen
        check_all_listed(run, manifest.entries)
    except RunError as err:
        raise DatasetError(str(err)) from None
    return sorted(manifest.entries, key=lambda e: e["episode"])


def load_runs(run_dirs: Sequence[Path], progress: Reporter = SILENT) -> list[EpisodeTransitions]:
    """Every manifest episode of every run, all verified before the first is read (and before the
    progress bar starts, so a refused run's line stands alone)."""
    checked: list[tuple[Path, list[dict]]] = []
    contents: dict[str, str] = {}
    seen: dict[str, Path] = {}
    for run in map(Path, run_dirs):
        entries = verified_entries(run, contents)
        for e in entries:
            eid = episode_id(run, e)
            if eid in seen:
                raise DatasetError(f"two runs are both named {run.resolve().name!r} ({seen[eid]} and {run}); "
                                   f"rename one so episode ids stay unique")
            seen[eid] = run
        checked.append((run, entries))
    for run, entries in checked:  # an imported recording that is, or holds, another given run's episode file
        for e in entries:
            for sha in [e.get("source_sha256"), *e.get("exported_sha256", [])]:
                if sha in contents:
                    raise DatasetError(f"{run} episode {e['episode']} was imported from a recording of "
                                       f"{contents[sha]}, which is given too: the same recording may be used "
                                       f"once; leave one of the two runs out")
    out: list[EpisodeTransitions] = []
    progress.start("read runs", sum(len(entries) for _, entries in checked))
    for run, entries in checked:
        for e in entries:
            ep = read_episode(run / e["file"])
            if not e.get("salvaged") and len(ep.transitions) != e["n_transitions"]:
                raise DatasetError(f"{ep.path} holds {len(ep.transitions)} transitions, its metadata and "
                                   f"manifest line {e['n_transitions']}; {FIX}")
            # the task its line (checked against run.json above) gives: the one declared source of it
            out.append(EpisodeTransitions(episode_id(run, e), e["task"], ep.transitions))
            progress.advance()
    return out
