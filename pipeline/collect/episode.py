"""One collection episode: plan with a planning mode, execute in the world, and record what every
model predicted for every executed transition, into one episode MCAP."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

from pydantic import ValidationError

from pipeline import package_version
from pipeline.runs.format import EpisodeFileError
from pipeline.runs.reader import read_episode
from pipeline.runs.run_dir import episode_file
from pipeline.runs.schemas import PlanStats
from pipeline.runs.writer import write_episode
from planner.digest import sha256_file
from planner.deviation import deviation
from planner.planning import ModelPool, PlannerSettings, plan_and_execute
from planner.records import ModelPrediction, PlanRecord, Transition
from planner.state import State
from planner.tasks import Task
from planner.world.world import PybulletWorld

_MDES: dict[tuple[str, str], object] = {}
ROUND_KEYS = ("round", "mdes", "explore_band", "explore", "committee")  # EpisodeSpec.extra's keys


def model_pool(task: str, sim_workers: int = 1, sim_backend: str = "process") -> ModelPool:
    """A fresh set of the task's models for one job (an episode or a trial), closed when it ends.
    Jobs never share an in-process model: while the model's box could move, a rollout depended
    slightly on the rollouts before it in its client, and a pool kept per worker made an episode's
    plan depend on which episodes its worker had run before (RodInDrawer, 1 against 2 workers). The
    simulator workers of `sim_workers` > 1 are shared (planner.models.sim_pools): their predictions
    are checked to be independent of what they predicted before (tests/test_sim_pool.py)."""
    return ModelPool(Task(task), sim_workers, sim_backend)


def load_mdes(mdes_dir: str | None, task: str):
    if mdes_dir is None:
        return None
    key = (mdes_dir, task)
    if key not in _MDES:
        from planner.mde import MDESet

        _MDES[key] = MDESet.load(Path(mdes_dir), task)
    return _MDES[key]


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything an episode job needs; picklable, so it runs in any worker."""

    run_dir: str
    index: int
    task: str
    seed: int
    method: str
    planner: PlannerSettings
    base_seed: int
    recipe: str
    mdes_dir: str | None = None
    explore_band: float = 0.0  # > 0: plan with the MDEs' exploring thresholds (MDESet.exploring)
    explore: str = "widen"  # how (planner.constants.EXPLORE_RULES)
    committee: tuple[str, ...] = ()  # MDE dirs beside mdes_dir: plan with their disagreement (Committee)
    round: int | None = None  # the collection round (pipe reproduce --rounds), None for one-shot
    sim_workers: int = 1  # workers for the simulator's predictions (planner.models.sim_pool)
    sim_backend: str = "process"  # where they run: "process", or "ray" (actors) when the job runs on Ray

    @property
    def extra(self) -> dict:
        """What a round records in the manifest and the metadata (ROUND_KEYS): the round and the MDEs
        that planned."""
        if self.round is None:
            return {}
        rule = {"explore": self.explore} if self.explore_band > 0 or self.committee else {}
        if self.committee:
            rule["committee"] = list(self.committee)
        return {"round": self.round, "mdes": self.mdes_dir, "explore_band": self.explore_band, **rule}

    @property
    def file(self) -> str:
        return episode_file(self.index)


def predict_all(pool: ModelPool, task: Task, skill: str, before: State, params, after: State) -> list[ModelPrediction]:
    """Every model's prediction from the same observed start state and parameters."""
    out = []
    for name in task.models:
        model = pool.get(name)
        t0 = time.perf_counter()
        pred = model.predict_batch(skill, before.vec[None], params[None])[0]
        dt = time.perf_counter() - t0
        out.append(ModelPrediction(name, pred, float(deviation(pred, after.vec)), dt))
    return out


def collect_episode(spec: EpisodeSpec) -> dict:
    """Run one episode and write its file; returns its manifest entry."""
    with model_pool(spec.task, spec.sim_workers, spec.sim_backend) as pool:
        return _collect_episode(spec, pool)


def _collect_episode(spec: EpisodeSpec, pool: ModelPool) -> dict:
    task = Task(spec.task)
    pre = load_mdes(spec.mdes_dir, spec.task)
    if pre is not None and spec.committee:
        from planner.mde import Committee

        pre = Committee((pre, *(load_mdes(d, spec.task) for d in spec.committee)))
    elif pre is not None and spec.explore_band > 0:
        pre = pre.exploring(spec.explore, spec.explore_band)
    t_wall = time.perf_counter()
    with PybulletWorld(record=True) as world:
        start = world.reset(task, spec.seed)
        true_before = world.true_state()
        frames = list(world.start_frames)
        outcome = plan_and_execute(world, task, start, spec.method, pool, pre, spec.planner, spec.seed)
        result, execution = outcome.result, outcome.execution
        transitions: list[Transition] = []
        for i, ex in enumerate(execution.steps if execution else []):
            frames.extend(ex.info.frames)
            preds = predict_all(pool, task, ex.step.skill, ex.before, ex.step.params, ex.after)
            transitions.append(Transition(
                index=i, skill=ex.step.skill, params=ex.step.params, state_before=ex.before.vec,
                state_after=ex.after.vec, terminated=ex.info.terminated, exec_time_s=ex.info.exec_time_s,
                t_start=ex.info.t_start, t_end=ex.info.t_end, predictions=preds,
                true_before=true_before.vec, true_after=ex.info.true_state.vec,
            ))
            true_before = ex.info.true_state
        profile = world.profile_dict()
    goal = outcome.goal_reached
    stats = result.to_dict()
    plan = PlanRecord(spec.method, result.plan_found, result.steps, stats)
    metadata = {
        "task": spec.task, "seed": spec.seed, "episode": spec.index, "base_seed": spec.base_seed,
        "recipe": spec.recipe, "planner": spec.method, "world_profile": profile,
        "planner_settings": asdict(spec.planner),
        "package_version": package_version(), "plan_found": result.plan_found, "goal_reached": goal,
        "stop_reason": result.stop_reason, **spec.extra,
    }
    path = Path(spec.run_dir) / spec.file
    path.parent.mkdir(parents=True, exist_ok=True)
    sha = write_episode(path, metadata=metadata, frames=frames, transitions=transitions, plan=plan)
    return _entry(spec, transitions, result.plan_found, goal, sha, result.stop_reason, result.stats.planning_time_s,
                  wall_time_s=round(time.perf_counter() - t_wall, 3))


def _entry(spec: EpisodeSpec, transitions: list[Transition], plan_found: bool, goal: bool, sha: str,
           stop_reason: str, planning_time_s: float, **more) -> dict:
    """The manifest entry of the spec's episode file."""
    return {
        "episode": spec.index, "file": spec.file, "task": spec.task, "seed": spec.seed, "planner": spec.method,
        "n_transitions": len(transitions), "plan_found": plan_found, "goal_reached": goal,
        "sha256": sha, "stop_reason": stop_reason, "planning_time_s": round(planning_time_s, 4), **more,
        "skills": [t.skill for t in transitions], **spec.extra,
    }


def adopted_entry(spec: EpisodeSpec, path: Path) -> dict | None:
    """The manifest entry of a finished episode file whose manifest line was lost (a stop between the
    file's rename and the line's append, or a manifest deleted), when the file reads whole and its
    metadata records what the spec fixes: the same task, seed, number, planning mode, planner
    settings, recipe and round. Collection is deterministic, so collecting it again would write the
    same episode. None for any other file (it goes to broken/ and the episode is collected again)."""
    try:
        ep = read_episode(path)
        stats = PlanStats.model_validate(ep.plan.stats)
    except (EpisodeFileError, ValidationError):
        return None
    fixed = {"task": spec.task, "seed": spec.seed, "episode": spec.index, "base_seed": spec.base_seed,
             "recipe": spec.recipe, "planner": spec.method, "planner_settings": asdict(spec.planner), **spec.extra}
    if any(ep.metadata.get(k) != v for k, v in fixed.items()) or any(
            k in ep.metadata and k not in fixed for k in ROUND_KEYS):  # a round's episode is no one-shot one
        return None
    goal = ep.metadata.get("goal_reached")  # typed by EpisodeMetadata where present
    if goal is None:
        return None
    return _entry(spec, ep.transitions, ep.plan.plan_found, goal, sha256_file(path), stats.stop_reason,
                  stats.stats.planning_time_s)
