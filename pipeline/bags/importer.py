"""`pipe import-bag`: robot recordings -> a run directory, so MDEs can be trained on real transitions.

Each bag becomes one episode: at every skill's start and end the observed state is the latest pose
of each mapped topic; every model of the task predicts from the start state and the parameters,
scored against the end state exactly as `pipe collect` does (`predict_all`). Everything is read,
checked and predicted before anything is written; a new run directory is built under a hidden
temporary name and renamed into place, so a failure leaves no RUN behind.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, ClassVar, Protocol

import numpy as np
from pydantic import Field

from pipeline import atomic, package_version
from pipeline.bags.mapping import Mapping, load_mapping
from pipeline.bags.reader import read_bag
from pipeline.bags.spans import skill_spans
from pipeline.bags.states import frames, state_at
from pipeline.readable import special_kind
from pipeline.reporting import SILENT, Reporter
from pipeline.collect.episode import predict_all
from pipeline.runs.manifest import EPISODES, RunError, read_manifest, write_manifest
from pipeline.runs.run_dir import RUN_INFO, RunDir, episode_file, read_run_info, verify_run, write_identity
from pipeline.runs.writer import write_episode
from pipeline.sole_writer import sole_writer
from planner.digest import sha256_tree
from planner.errors import UserError
from planner.records import Frame, PlanRecord, PlanStep, Transition
from planner.schema import Bool, request
from planner.skills import terminated
from planner.state import State
from planner.tasks import Task

PLANNER = "imported"  # the manifest's planner field: no planner chose these skills
SOURCE = "import-bag"
_NS = 1_000_000_000


class ModelSource(Protocol):
    """What predict_all needs: a model by name (planner.planning.ModelPool)."""

    def get(self, name: str): ...


@request
class ImportRequest:
    bags: Annotated[tuple[Path, ...], Field(min_length=1)]
    mapping_path: Path
    out: Path
    append: Bool = False

    OPTIONS: ClassVar[dict[str, str]] = {"bags": "BAG", "mapping_path": "--mapping"}

    def __post_init__(self) -> None:
        for bag in self.bags:
            if not bag.exists():
                raise UserError(f"bag {bag} not found")
            kind = special_kind(bag)  # reading one (its digest first) would block or never end
            if kind is not None:
                raise UserError(f"bag {bag} is {kind}; give a ROS 1 bag, a rosbag2 folder or an MCAP file")
        out = self.out
        if out.exists() and not out.is_dir():
            raise RunError(f"{out} is a file, not a run directory; choose another --out")
        if out.exists() and any(out.iterdir()) and not self.append:
            raise RunError(f"{out} already exists; choose a new --out, or pass --append to add episodes to it")

    def identity(self, task: str) -> dict:
        """run.json of an imported run: appending must agree on it (no mixing with collected runs)."""
        return {"source": SOURCE, "task": task}


@dataclass
class ImportedEpisode:
    bag: Path
    metadata: dict
    frames: list[Frame]
    transitions: list[Transition]
    plan: PlanRecord
    goal_reached: bool


@dataclass
class ImportSummary:
    run_dir: Path
    entries: list[dict] = field(default_factory=list)  # the manifest lines written now


def build_episode(bag: Path, mapping: Mapping, mapping_path: Path, models: ModelSource, index: int,
                  source_sha256: str | None = None) -> ImportedEpisode:
    """Read one bag and turn its skills into transitions with every model's prediction (nothing written);
    `source_sha256`: the bag's content digest, recorded so that the recording is never imported twice."""
    data = read_bag(bag, mapping)
    task = Task(mapping.task)
    transitions: list[Transition] = []
    for k, span in enumerate(skill_spans(data, mapping)):
        t0 = data.start_ns + round(span.t_start * _NS)
        t1 = data.start_ns + round(span.t_end * _NS)
        before = state_at(data, mapping, t0, f"the {span.skill} start")
        after = state_at(data, mapping, t1, f"the {span.skill} end")
        params = np.asarray(span.params, dtype=np.float64)
        preds = predict_all(models, task, span.skill, before, params, after)
        transitions.append(Transition(
            index=k, skill=span.skill, params=params, state_before=before.vec, state_after=after.vec,
            terminated=terminated(span.skill, params, after.ee[:3], float(after.ee[3]), after.gripper_width),
            exec_time_s=span.t_end - span.t_start, t_start=span.t_start, t_end=span.t_end, predictions=preds,
        ))
    goal = bool(task.is_goal(State(transitions[-1].state_after)))
    plan = PlanRecord(
        method=PLANNER, plan_found=True,
        steps=[PlanStep(t.skill, t.params, PLANNER, t.state_after) for t in transitions],
        stats={"source": SOURCE, "n_skills": len(transitions)},
    )
    metadata = {
        "task": mapping.task, "seed": index, "episode": index, "planner": PLANNER, "source": SOURCE,
        "source_bag": str(Path(bag).resolve()), "source_sha256": source_sha256, "source_format": data.kind,
        "exported_sha256": list(data.exported_sha256),
        "mapping": mapping.to_dict(), "mapping_file": str(Path(mapping_path).resolve()),
        "time_origin_ns": data.start_ns, "package_version": package_version(),
        "plan_found": True, "goal_reached": goal, "world_profile": None,
    }
    return ImportedEpisode(Path(bag), metadata, frames(data, mapping.frame_rate_hz), transitions, plan, goal)


def _write(run_dir: Path, index: int, ep: ImportedEpisode) -> dict:
    file = episode_file(index)
    (run_dir / EPISODES).mkdir(parents=True, exist_ok=True)
    sha = write_episode(run_dir / file, metadata=ep.metadata, frames=ep.frames, transitions=ep.transitions,
                        plan=ep.plan)
    return {
        "episode": index, "file": file, "task": ep.metadata["task"], "seed": index, "planner": PLANNER,
        "n_transitions": len(ep.transitions), "plan_found": True, "goal_reached": ep.goal_reached,
        "sha256": sha, "source_bag": ep.metadata["source_bag"],
        "source_sha256": ep.metadata["source_sha256"], "exported_sha256": ep.metadata["exported_sha256"],
        "skills": [t.skill for t in ep.transitions],
    }


def _write_new_run(out: Path, identity: dict, episodes: list[ImportedEpisode]) -> list[dict]:
    """Build the whole run under a hidden name, then rename: RUN appears complete or not at all."""
    with atomic.staged_dir(out, "importing") as tmp:
        entries = [_write(tmp, int(ep.metadata["episode"]), ep) for ep in episodes]  # each file fsynced
        write_manifest(tmp, entries)
        write_identity(tmp, identity)
        if out.exists():
            out.rmdir()  # checked empty by the request
        os.rename(tmp, out)
    atomic.fsync_dir(out.parent)
    return entries


def _next_index(out: Path) -> int:
    have, _bad = read_manifest(out)
    return max((int(e["episode"]) for e in have), default=-1) + 1


def _refuse_repeats(run_dir: Path | None, bags: list) -> list[str]:
    """Each recording is imported once: twice, its transitions could land in train and test alike. A
    recording is known by its path and by its content (a copy elsewhere is the same recording); returns
    each bag's content digest."""
    have: dict[str, int] = {}
    for e in [] if run_dir is None else read_manifest(run_dir)[0]:
        for key in ("source_bag", "source_sha256"):
            if e.get(key):
                have[e[key]] = e["episode"]
    digests = []
    for bag in bags:
        source, digest = str(Path(bag).resolve()), sha256_tree(bag)
        for known in (source, digest):
            if known in have:
                where = f"episode {have[known]} of {run_dir}" if have[known] >= 0 else "another of the bags given"
                raise RunError(f"{bag} is already imported ({where}); each recording is imported once, so that "
                               f"its transitions stay in one split")
            have[known] = -1
        digests.append(digest)
    return digests


def _append(run: RunDir, identity: dict, new: bool, episodes: list[ImportedEpisode]) -> list[dict]:
    """All or nothing, as for a new run: every episode file is written (each atomically), then one
    manifest rewrite lists them all. An interrupted append leaves the manifest as it was; the files it
    had written, unlisted, go to broken/ when the same import runs again."""
    if new:  # a non-empty directory that is no run yet
        write_identity(run.path, identity)
    kept = verify_run(run.path).good  # damaged or unlisted files of an earlier attempt: moved aside
    entries = [_write(run.path, int(ep.metadata["episode"]), ep) for ep in episodes]
    write_manifest(run.path, kept + entries)
    return entries


def import_bags(req: ImportRequest, *, models: ModelSource | None = None, progress: Reporter = SILENT) -> ImportSummary:
    with sole_writer(Path(req.out)):  # one run writes a run directory at a time
        return _import_bags(req, models, progress)


def _import_bags(req: ImportRequest, models: ModelSource | None, progress: Reporter) -> ImportSummary:
    mapping = load_mapping(req.mapping_path)
    identity = req.identity(mapping.task)
    out = Path(req.out)
    appending = req.append and out.is_dir() and any(out.iterdir())
    first, run, new = 0, RunDir(out), False
    if appending:
        if (out / RUN_INFO).exists() and read_run_info(out, "choose another --out").get("source") != SOURCE:
            raise RunError(f"{out} is a run `pipe collect` made; --append adds recordings only to a run of "
                           f"`pipe import-bag`: choose another --out")
        new = run.check(identity)  # fail before the slow part
        first = _next_index(out)
    digests = _refuse_repeats(out if appending else None, req.bags)
    own_pool = None
    if models is None:
        from planner.planning import ModelPool

        models = own_pool = ModelPool(Task(mapping.task))
    episodes: list[ImportedEpisode] = []
    try:
        progress.start("import", len(req.bags))
        for i, bag in enumerate(req.bags):
            episodes.append(build_episode(Path(bag), mapping, req.mapping_path, models, first + i, digests[i]))
            n = sum(len(e.transitions) for e in episodes)
            progress.advance(f"{Path(bag).name}: {n} transitions")
    finally:
        if own_pool is not None:
            own_pool.close()
    entries = _append(run, identity, new, episodes) if appending else _write_new_run(out, identity, episodes)
    return ImportSummary(out, entries)
