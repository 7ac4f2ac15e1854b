"""`pipe collect`: planner-driven episodes into a run directory, resumable and parallel."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, ClassVar

from pydantic import Field

from pipeline.collect.episode import EpisodeSpec, adopted_entry, collect_episode, load_mdes
from pipeline.executors import Executor, check_executor, check_sim_workers, ensure_ray, hand_over, run_jobs, sim_backend
from pipeline.recipe import CollectConfig
from pipeline.reporting import SILENT, Reporter
from pipeline.runs.run_dir import RunDir, Verification, check_run_dir
from pipeline.runs.schemas import EpisodeCount
from pipeline.seeds import job_seed
from pipeline.sole_writer import sole_writer
from planner.constants import DISAGREEMENT
from planner.errors import UserError
from planner.methods import LEARNED, Methods, needing_mdes
from planner.schema import AtLeastOne, ExploreRule, Int, Number, Seed, Str, TaskName, request


@request
class CollectRequest:
    """What `pipe collect` (and a reproduction's collect stage) is asked for, declared: a refusal is
    one line naming the option."""

    run_dir: Path
    task: TaskName
    episodes: EpisodeCount
    seed: Seed = 0
    workers: AtLeastOne = 1
    executor: Executor = "local"
    ray_address: Str | None = None
    config: CollectConfig = field(default_factory=CollectConfig)
    recipe_name: Str = "default"
    mdes_dir: Path | None = None
    # collection rounds (pipeline.rounds): episode numbers start here (seeds follow the number, so a
    # round's episodes start where one-shot collection's episodes of the same numbers do), the
    # planning modes in rotation, and ours' exploration on every other episode of ours
    first_index: Annotated[Int, Field(ge=0)] = 0
    rotation: Methods | None = None
    explore_band: Annotated[Number, Field(ge=0)] = 0.0
    explore: ExploreRule = "widen"
    # with "disagreement": the MDE dirs that join `mdes_dir` in the committee (planner.mde.Committee)
    committee: tuple[Path, ...] = ()
    round: Annotated[Int, Field(ge=0)] | None = None
    sim_workers: AtLeastOne = 1  # processes for each plan's simulator predictions: the same episodes, faster

    OPTIONS: ClassVar[dict[str, str]] = {"run_dir": "--out", "mdes_dir": "--mdes"}

    def __post_init__(self) -> None:
        # what the declared fields cannot say alone: their combinations and the file system
        check_executor(self.executor, self.ray_address, self.workers)
        check_sim_workers(self.executor, self.workers, self.sim_workers)
        check_run_dir(self.run_dir)
        if self.mdes_dir is not None and not self.mdes_dir.is_dir():
            raise UserError(f"MDE directory {self.mdes_dir} does not exist; give a directory written by `pipe train`")
        if self.mdes_dir is not None and (self.explore == DISAGREEMENT) != bool(self.committee):
            raise UserError(f"exploration by {DISAGREEMENT} needs a committee of MDE dirs beside --mdes, and only it "
                            f"uses one; got rule {self.explore!r} with {len(self.committee)} other MDE dirs")
        for d in self.committee:
            if not d.is_dir():
                raise UserError(f"committee MDE directory {d} does not exist; give directories written by `pipe train`")
        learned = needing_mdes(self.methods)
        if learned and self.mdes_dir is None:  # without MDEs it would plan as another method under its name
            raise UserError(f"the planning modes in rotation include {learned[0]}, which plans with learned MDEs; "
                            f"give --mdes, or leave {learned[0]} out of the recipe's collect.methods")

    @property
    def methods(self) -> tuple[str, ...]:
        if self.rotation is not None:
            return self.rotation
        # with learned MDEs the planner itself joins the rotation, as in iterative data collection
        return self.config.methods_for(self.task) + ((LEARNED,) if self.mdes_dir is not None else ())

    @property
    def indices(self) -> range:
        return range(self.first_index, self.first_index + self.episodes)

    def identity(self) -> dict:
        """What fixes the episodes: a rerun must agree on all of it to resume."""
        # the default rule is left out, so runs made before there was a choice still resume
        rule = {} if self.explore == "widen" else {"explore": self.explore}
        if self.committee:
            rule["committee"] = [str(d.resolve()) for d in self.committee]
        rounds = {} if self.round is None else {
            "round": self.round, "first_index": self.first_index, "explore_band": self.explore_band, **rule}
        return {
            "task": self.task, "seed": self.seed, "methods": list(self.methods),
            "planner": asdict(self.config.planner),  # every setting, the drop-yaw spread among them
            "mdes": None if self.mdes_dir is None else str(Path(self.mdes_dir).resolve()),
            **rounds,
        }

    def spec(self, index: int) -> EpisodeSpec:
        # by the episode's number, so a numbered episode plans as one-shot collection's would
        methods = self.methods
        method = methods[index % len(methods)]
        # every other episode of ours explores, counted by ours' turns in the rotation (with ours
        # alone in it, the odd-numbered episodes)
        turn = (index // len(methods)) * methods.count(LEARNED) + methods[:index % len(methods)].count(LEARNED)
        explores = method == LEARNED and turn % 2 == 1
        committee = tuple(str(d.resolve()) for d in self.committee) if explores else ()
        explore = self.explore_band if explores and not committee else 0.0  # a committee needs no band
        return EpisodeSpec(
            run_dir=str(self.run_dir), index=index, task=self.task,
            seed=job_seed(self.seed, "collect", self.task, index),
            method=method,
            planner=self.config.planner,
            base_seed=self.seed, recipe=self.recipe_name,
            mdes_dir=None if self.mdes_dir is None else str(Path(self.mdes_dir).resolve()),
            explore_band=explore, explore=self.explore, committee=committee, round=self.round,
            sim_workers=self.sim_workers,
            sim_backend=sim_backend(self.executor),
        )


@dataclass
class CollectSummary:
    run_dir: Path
    verification: Verification
    new: list[dict]
    entries: list[dict]  # every episode of the run after this call

    def rows(self) -> list[tuple[str, str]]:
        e = self.entries
        n = len(e)
        per_skill = Counter(s for x in e for s in x.get("skills", []))
        modes = Counter(x["planner"] for x in e)
        return [
            ("episodes", f"{n} ({len(self.new)} collected now, {len(self.verification.good)} verified)"),
            ("broken files moved aside", str(len(self.verification.broken))),
            ("unlisted files adopted", str(len(self.verification.adopted))),
            ("transitions", str(sum(x["n_transitions"] for x in e))),
            ("transitions per skill", ", ".join(f"{k} {v}" for k, v in sorted(per_skill.items())) or "-"),
            ("plan found", f"{sum(x['plan_found'] for x in e)}/{n}"),
            ("goal reached", f"{sum(x['goal_reached'] for x in e)}/{n}"),
            ("planning modes", ", ".join(f"{k} {v}" for k, v in sorted(modes.items()))),
        ]


def _adopted(req: CollectRequest, path: Path) -> dict | None:
    """The manifest entry of an unlisted file that is the episode this run collects under its name
    (verify_run lists it only when the entry names that very file)."""
    number = path.stem.removeprefix("episode_")
    if not number.isdigit() or int(number) not in req.indices:
        return None
    return adopted_entry(req.spec(int(number)), path)


def collect(req: CollectRequest, *, progress: Reporter = SILENT) -> CollectSummary:
    with sole_writer(req.run_dir):  # one run writes a run directory at a time
        return _collect(req, progress)


def _collect(req: CollectRequest, progress: Reporter) -> CollectSummary:
    run_dir, run = req.run_dir, RunDir(req.run_dir)
    new_run = run.check(req.identity())
    for mdes in (req.mdes_dir, *req.committee):  # a missing or damaged MDE set fails before the run is touched
        # keyed as the episodes load it (EpisodeSpec's resolved path), so a serial run loads each set once
        load_mdes(None if mdes is None else str(Path(mdes).resolve()), req.task)
    if req.executor == "ray":
        ensure_ray(req.ray_address)  # fail before touching the run
    v = run.open(req.identity(), new_run, adopt=lambda path: _adopted(req, path))
    have = {e["episode"] for e in v.good}
    todo = [req.spec(i) for i in req.indices if i not in have]
    entries = list(v.good)
    new: list[dict] = []
    progress.start(f"collect {req.task}", len(todo))

    def record(_: int, entry: dict) -> None:
        run.append(entry)  # only after the episode file is complete under its name
        new.append(entry)
        entries.append(entry)
        n_tr = sum(x["n_transitions"] for x in new)
        goals = sum(x["goal_reached"] for x in new)
        progress.advance(f"{n_tr} transitions, goal {goals}/{len(new)}")

    hand_over(run_jobs(collect_episode, todo, workers=req.workers, executor=req.executor,
                       ray_address=req.ray_address, sim_workers=req.sim_workers), record)
    entries.sort(key=lambda e: e["episode"])
    return CollectSummary(run_dir, v, sorted(new, key=lambda e: e["episode"]), entries)
