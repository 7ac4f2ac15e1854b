"""Declared schemas of the files the pipeline reads: a manifest line, run.json, an episode's metadata
(and its plan's statistics, which an adopting resume reads), a trials.jsonl line, dataset.json,
eval.json, a collection round's round.json and the record `pipe export-bag` leaves in a rosbag2
folder (an MDE's meta.json is declared in planner/mde_meta.py, as the planner reads it).

Every reader (collect's resume, doctor, augment, inspect, view, export, train, eval) validates through
these models, so they all refuse the same things; `schema_error` turns pydantic's ValidationError into
the one line the CLI prints (file, line, field, fix).

Unknown keys are allowed and never read (the writers record extra facts for people: stop_reason,
wall_time_s, ...); every key a reader reads is declared here, strictly typed and range-checked.
"""

from __future__ import annotations

import posixpath
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from planner.constants import DEVIATIONS, METHODS, MODELS, TASK_MODELS, TASK_SKILLS
from planner.domain import PlannerSettings
from planner.pairs import pair_name
from planner.search import ANCHOR
from planner.state import STATE_DIM, layout
from planner.schema import (  # noqa: F401  (SchemaError, schema_error, validate: used by the readers)
    Count, Finite, Int, ModelName, NonNegative, SchemaError, Sha256, SkillName, TaskName, ThisVersion, one_of,
    schema_error, validate,
)

EPISODES = "episodes"  # the folder of a run that holds its episode files
MAX_EPISODE = 10**7  # far above any run; bounds ids read from a hand-edited manifest, and --episodes
MAX_TRIALS = 10**7  # the same for an evaluation's trials per method and task (--trials)
EpisodeCount = Annotated[Int, Field(ge=1, le=MAX_EPISODE)]  # episodes a run holds (--episodes, a recipe's)
TrialCount = Annotated[Int, Field(ge=1, le=MAX_TRIALS)]  # trials per method and task (--trials, a recipe's)
# a method named in a file; a file's refusal lists the names (planner.methods.MethodName words the CLI's)
MethodField = one_of(METHODS, "method")


def episode_file(index: int) -> str:
    """The one file name an episode may have, relative to its run: episodes/episode_000003.mcap."""
    return f"{EPISODES}/episode_{index:06d}.mcap"


def check_relative_file(value: str) -> str:
    """A normalised relative POSIX path inside the run's episodes/ folder (no '..', no absolute path)."""
    if ("\\" in value or "\x00" in value or value.startswith("/") or posixpath.normpath(value) != value
            or len(value.split("/")) != 2 or value.split("/")[0] != EPISODES or not value.endswith(".mcap")):
        raise ValueError(f"must be a relative path {EPISODES}/<name>.mcap inside the run")
    return value


class ManifestLine(BaseModel):
    """One line of manifest.jsonl: a finished episode and the file that holds it."""

    model_config = ConfigDict(strict=True, extra="allow")

    episode: int = Field(ge=0, lt=MAX_EPISODE)
    file: str
    task: TaskName
    seed: int = Field(ge=0)
    planner: str = Field(min_length=1)
    n_transitions: int = Field(ge=0)
    plan_found: bool
    goal_reached: bool
    sha256: Sha256
    # an imported episode: the recording's digest, and the episode files of this project it holds
    # when it is a folder `pipe export-bag` wrote (augment refuses them beside their runs)
    source_sha256: Sha256 | None = None
    exported_sha256: list[Sha256] = Field(default_factory=list)
    source_bag: str | None = Field(default=None, min_length=1)  # the recording's path, when imported
    skills: list[SkillName] = Field(default_factory=list)  # the transitions' skills, in order
    salvaged: bool = False  # a prefix `pipe doctor --repair` kept of a damaged file

    @field_validator("file")
    @classmethod
    def _inside_run(cls, v: str, info: ValidationInfo) -> str:
        check_relative_file(v)
        episode = info.data.get("episode")  # validated first (declared first); absent when it failed
        if episode is not None and v != episode_file(episode):  # one file per episode
            raise ValueError(f"episode {episode} must be in {episode_file(episode)}, not another episode's file")
        return v



class EpisodeMetadata(BaseModel):
    """An episode file's `episode` metadata record (pipeline/runs/format.py::episode_metadata). The
    writer's own keys are required; the keys collect and import record, which doctor, inspect, view
    and export read, are typed where present (an episode written by other code may leave them out)."""

    model_config = ConfigDict(strict=True, extra="allow")

    schema_version: ThisVersion
    n_frames: Count
    n_transitions: Count
    task: TaskName | None = None
    seed: int | None = Field(default=None, ge=0)
    episode: int | None = Field(default=None, ge=0, lt=MAX_EPISODE)
    planner: str | None = Field(default=None, min_length=1)
    plan_found: bool | None = None
    goal_reached: bool | None = None
    # the order of the state vector's fields: another one would be read into the wrong fields
    state_layout: dict | None = None

    @field_validator("state_layout")
    @classmethod
    def _this_layout(cls, v: dict | None) -> dict | None:
        if v is not None and v != layout():
            raise ValueError(f"not the state layout this version reads (fields {', '.join(layout()['fields'])})")
        return v


class SearchTotals(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow")

    planning_time_s: NonNegative


class PlanStats(BaseModel):
    """An episode's /mde/plan statistics (stats_json: planner.search's result), as far as a resume
    that adopts an unlisted episode file reads them into its manifest line."""

    model_config = ConfigDict(strict=True, extra="allow")

    stop_reason: str = Field(min_length=1)
    stats: SearchTotals


class RunInfo(BaseModel):
    """run.json: what fixes a run's episodes (collect's identity, or an import's source)."""

    model_config = ConfigDict(strict=True, extra="allow")

    schema_version: ThisVersion
    task: TaskName
    seed: int | None = Field(default=None, ge=0)
    # collect's: the planning modes in rotation and the planner's settings (an import has neither)
    methods: list[MethodField] | None = None
    planner: PlannerSettings | None = None


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow")


class PlanStep(_Strict):
    skill: SkillName
    model: ModelName
    params: list[Finite]


class Verdict(_Strict):
    """One model's prediction of an executed step, judged against what was observed after it."""

    wrong: bool
    deviation: NonNegative
    contact_mismatches: Count


class ExecutedStep(_Strict):
    """An executed step of a trial: the model it was planned with and every model's verdict on it."""

    skill: SkillName
    model: ModelName
    terminated: bool
    models: dict[ModelName, Verdict] = Field(min_length=1)

    @model_validator(mode="after")
    def _planned_with_is_judged(self) -> "ExecutedStep":
        if self.model not in self.models:
            raise ValueError(f"the step was planned with {self.model}, which has no verdict in models")
        return self


class TreeNode(_Strict):
    """A state the planner expanded, and the queue it came from (for `pipe view`)."""

    queue: one_of((ANCHOR, *MODELS), "queue")
    state: list[Finite] = Field(min_length=STATE_DIM, max_length=STATE_DIM)


class TrialLine(_Strict):
    """One line of an evaluation's trials.jsonl: a finished trial (pipeline/evaluate/trial.py)."""

    task: TaskName
    method: MethodField
    seed: int = Field(ge=0)
    trial: int | None = Field(default=None, ge=0)
    plan_found: bool
    goal_reached: bool
    planning_time_s: NonNegative
    model_evals: dict[SkillName, dict[ModelName, Count]]  # per skill, per model
    plan: list[PlanStep]
    executed: list[ExecutedStep]
    tree: list[TreeNode] = Field(default_factory=list)  # recorded when the evaluation asked for it

    @model_validator(mode="after")
    def _the_task_s_skills_and_models(self) -> "TrialLine":
        skills, models = TASK_SKILLS[self.task], TASK_MODELS[self.task]
        for what, steps in (("plan", self.plan), ("executed", self.executed)):
            for i, step in enumerate(steps):
                if step.skill not in skills or step.model not in models:
                    raise ValueError(f"{what} step {i}: {step.skill} with {step.model} is not one of "
                                     f"{self.task}'s skills and models")
        return self


TABLES_DIR = "tables"  # the folder of a dataset directory that holds its pair tables
DATASET_FILE = "dataset.json"  # a dataset directory's description (`Dataset`), written last
METRICS_FILE = "metrics.json"  # an MDE directory's training metrics, written last
EVAL_INFO = "eval.json"  # an evaluation directory's identity: the MDEs and settings a resume must match
RESULTS_FILE = "results.json"  # an evaluation directory's results per task and method
SPLITS = ("train", "val", "test")
SplitName = one_of(SPLITS, "split")


def check_one_split_each(splits: dict[str, list[str]]) -> None:
    """The leak guard: an episode is in one split only."""
    seen: dict[str, str] = {}
    for split, episodes in splits.items():
        for e in episodes:
            if seen.setdefault(e, split) != split:
                raise ValueError(f"episode {e!r} is in both the {seen[e]} and the {split} split")


def table_file(name: str) -> str:
    """The one file a pair's table may have, relative to its dataset: tables/<skill>__<model>.parquet."""
    return f"{TABLES_DIR}/{name}.parquet"


class DatasetPair(_Strict):
    skill: SkillName
    model: ModelName
    file: str
    sha256: Sha256
    tasks: list[TaskName]

    @model_validator(mode="after")
    def _own_table(self) -> "DatasetPair":
        want = table_file(pair_name(self.skill, self.model))
        if self.file != want:  # never a path out of the dataset directory, never another pair's table
            raise ValueError(f"file must be {want}")
        return self


class DatasetParameters(_Strict):
    deviation: one_of(DEVIATIONS, "deviation measure")
    seed: int = Field(ge=0)
    n_noise: int = Field(ge=0)


class Dataset(_Strict):
    """dataset.json: what `pipe augment` built (pipeline/augment/tables.py); train reads it."""

    schema_version: ThisVersion
    parameters: DatasetParameters
    splits: dict[SplitName, list[str]]
    episode_tasks: dict[str, TaskName]
    pairs: dict[str, DatasetPair]
    content_hash: Sha256

    @model_validator(mode="after")
    def _pairs_by_name(self) -> "Dataset":
        for name, p in self.pairs.items():
            if name != pair_name(p.skill, p.model):
                raise ValueError(f"pair {name!r} holds {pair_name(p.skill, p.model)}; rebuild with `pipe augment`")
        check_one_split_each(self.splits)
        return self


class EvalTask(_Strict):
    """What one task's trials in an evaluation directory were made with: exactly what a resume
    compares (pipeline/evaluate/runner.py::identity), so no other key."""

    model_config = ConfigDict(strict=True, extra="forbid")

    seed: int = Field(ge=0)
    planner: dict
    mdes_digest: Sha256 | None  # None: the baselines alone, evaluated without MDEs


class EvalInfo(_Strict):
    """eval.json: per task, the MDEs and settings its trials were made with (a resume must agree)."""

    schema_version: ThisVersion
    tasks: dict[TaskName, EvalTask]


class CurveRow(_Strict):
    """One point of a learning curve or of collection rounds (pipeline/curve.py::point_rows)."""

    episodes: dict[TaskName, Count]
    total_episodes: Count
    task: TaskName
    method: MethodField
    trials: Count
    successes: Count
    success_rate: NonNegative
    success_ci95: list[NonNegative] = Field(min_length=2, max_length=2)
    trusted_and_wrong_rate: NonNegative | None
    # absent in rounds written before it was recorded, so that they still resume
    trusted_and_wrong_ci95: list[NonNegative] | None = Field(default=None, min_length=2, max_length=2)
    planning_time_s_median: NonNegative


class CurvePointRow(CurveRow):
    """A row of a learning curve: at the first `fraction` of the recipe's episodes per task."""

    fraction: float = Field(gt=0, le=1)


class CurveRecord(_Strict):
    """OUT/curve.json of `pipe learning-curve` (pipeline/curve.py): every point made in OUT so far."""

    recipe: str
    seed: Count
    points: list[CurvePointRow]


ROUNDS, ONE_SHOT = COLLECTIONS = ("rounds", "one-shot")  # how the episodes a round's MDEs learnt from were collected


class RoundRow(CurveRow):
    """A row of a collection round: ours after that round, on every round's episodes so far (or, for
    one-shot collection, on as many episodes collected at once)."""

    collection: one_of(COLLECTIONS, "collection")
    round: Count


RECIPE_FILE = "recipe.json"  # what a reproduction or learning curve was made with, written before its first stage


class RecipeRecord(_Strict):
    """OUT/recipe.json of `pipe reproduce` and `pipe learning-curve` (pipeline/reproduce.py::claim_output):
    the settings that decide what the output holds, so that a rerun with others cannot mix into it."""

    schema_version: ThisVersion
    recipe: dict[str, Any]


class RoundInfo(_Strict):
    """ROUND_k/round.json: a finished collection round (pipeline/rounds.py), written last; also
    ONE_SHOT/size_k/round.json, one-shot collection at round k's budget."""

    round: Count
    episodes: dict[TaskName, Count]
    splits: dict[SplitName, list[str]]
    rows: list[RoundRow]

    @model_validator(mode="after")
    def _one_round(self) -> "RoundInfo":
        check_one_split_each(self.splits)
        if len({r.collection for r in self.rows}) > 1:
            raise ValueError("rows of both collections, rounds and one-shot, in one round's file")
        for r in self.rows:
            if r.round != self.round or r.episodes != self.episodes:
                raise ValueError(f"a row of round {r.round} on {r.episodes} episodes in round {self.round}'s file")
        return self


class ExportedEpisode(_Strict):
    episode: Count
    file: str
    sha256: Sha256
    task: TaskName | None = None
    offset_s: NonNegative


class ExportRecord(_Strict):
    """The record `pipe export-bag` leaves in a rosbag2 folder's metadata.yaml (custom data)."""

    schema_version: ThisVersion
    run: str
    episodes: list[ExportedEpisode]


class BagFile(_Strict):
    path: str = Field(min_length=1)


class BagDuration(_Strict):
    nanoseconds: Count


class BagInfo(_Strict):
    """What the exporter's resume reads of rosbag2's own metadata.yaml."""

    files: list[BagFile]
    message_count: Count
    duration: BagDuration
