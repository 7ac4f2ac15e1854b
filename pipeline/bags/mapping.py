"""The TOML mapping of `pipe import-bag`: which bag topics hold the state and the executed skills.

Everything a user can get wrong is checked here by the file's declared schema (`MappingFile`), before
any bag is opened, and reported as one `MappingError` line naming the key. The records below are what
the import reads; the format is documented in docs/import-bag.md.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any, Optional, Union

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag, model_validator

from pipeline.runs.format import TF_MIN_RATE_HZ
from planner.constants import TASK_SKILLS
from planner.errors import UserError
from planner.schema import Number, Real, Str, TaskName, config, one_of, validate
from planner.skills import check_reach
from planner.world.world import RECORD_HZ

POSE_KEYS = ("ee", "rod0", "rod1", "drawer")
GRIPPER_KEY = "gripper"
TIME_SOURCES = ("log", "header")
# A run's /tf is sampled at >= TF_MIN_RATE_HZ (the episode file contract); by default an import samples
# the robot's poses at the rate the world records.
DEFAULT_FRAME_RATE_HZ = RECORD_HZ
DEFAULT_MAX_POSE_AGE_S = 1.0


class MappingError(UserError):
    """A mapping file that cannot be used; the message names the file and the key."""


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class PoseSource:
    """A pose topic: PoseStamped / TransformStamped, or a TFMessage topic plus the child frame to take."""

    key: str  # ee | rod0 | rod1 | drawer
    topic: str
    child_frame: str | None = None


@dataclass(frozen=True)
class GripperSource:
    """Gripper width: a JointState topic (the named joints' positions are summed) or a Float64 topic."""

    topic: str
    joints: tuple[str, ...] | None = None  # None: the Panda's two finger joints


@config
class SkillSpan:
    """One executed skill: name, parameters, and its start and end in seconds since the bag's start.
    Checked when made: the mapping's inline skills and a recording's skill events alike."""

    skill: Str
    params: tuple[Number, ...]
    t_start: Number
    t_end: Number

    @model_validator(mode="after")
    def _skill_and_times(self):
        # SkillError (a UserError, a ValueError) names the skill and its count, workspace or yaw: every
        # model predicts each skill, and none can command one out of the arm's reach
        check_reach(self.skill, self.params)
        if self.t_start < 0 or self.t_end <= self.t_start:
            raise ValueError(f"{self.skill}: needs 0 <= t_start < t_end, got t_start={self.t_start}, "
                             f"t_end={self.t_end}")
        return self


def check_spans(task: str, spans: list[SkillSpan] | tuple[SkillSpan, ...], where: str) -> None:
    """Skills of the task, in time order, one at a time (the state between them is what was observed)."""
    for i, s in enumerate(spans):
        if s.skill not in TASK_SKILLS[task]:
            raise UserError(
                f"{where}: skill {s.skill!r} at t={s.t_start:.3f} s is not a skill of {task} "
                f"({', '.join(TASK_SKILLS[task])})"
            )
        if i and s.t_start < spans[i - 1].t_end:
            prev = spans[i - 1]
            raise UserError(
                f"{where}: {s.skill} starts at t={s.t_start:.3f} s before {prev.skill} ends "
                f"(t={prev.t_end:.3f} s); skills must not overlap"
            )


@dataclass(frozen=True)
class Mapping:
    task: str
    poses: tuple[PoseSource, ...]
    gripper: GripperSource
    skills_topic: str | None = None
    skills: tuple[SkillSpan, ...] = ()
    time_source: str = "log"  # log: the bag's receive time; header: header.stamp where a message has one
    max_pose_age_s: float = DEFAULT_MAX_POSE_AGE_S
    frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ
    source: str = field(default="", compare=False)  # the file it came from, for messages

    def pose(self, key: str) -> PoseSource | None:
        return next((p for p in self.poses if p.key == key), None)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, written into every imported episode's metadata."""
        d = asdict(self)
        d.pop("source")
        if math.isinf(self.max_pose_age_s):
            d["max_pose_age_s"] = None  # JSON has no inf
        return d


# --------------------------------------------------------------------------- the file's schema

def _not_blank(v: str) -> str:
    if not v.strip():
        raise ValueError("must be a topic name, not empty or blank")
    return v


Topic = Annotated[Str, AfterValidator(_not_blank)]
Name = Annotated[Str, Field(min_length=1)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PoseTable(_Table):
    topic: Topic
    child_frame: Optional[Name] = None  # of a TFMessage topic


class GripperTable(_Table):
    topic: Topic
    joints: Optional[Annotated[tuple[Name, ...], Field(min_length=1)]] = None  # None: the Panda's finger joints


def _topic_or_table(keys: str):
    """A table's shorthand: a topic name alone stands for {topic = name}."""
    def table(v):
        if isinstance(v, str):
            return {"topic": v}
        if not isinstance(v, dict):
            raise ValueError(f"must be a topic name or a table {{{keys}}}")
        return v
    return BeforeValidator(table)


Pose = Annotated[PoseTable, _topic_or_table("topic, child_frame")]


class Topics(_Table):
    ee: Pose
    rod0: Pose
    rod1: Pose
    drawer: Optional[Pose] = None  # rod-in-drawer only
    gripper: Annotated[GripperTable, _topic_or_table("topic, joints")]


class SkillsTopic(_Table):
    topic: Topic


class MappingFile(_Table):
    """A mapping file as written (docs/import-bag.md): one topic per state part, and the skills either
    from a topic of events or as an inline list."""

    task: TaskName
    time: one_of(TIME_SOURCES, "time source") = "log"
    max_pose_age_s: Annotated[Real, Field(gt=0)] = DEFAULT_MAX_POSE_AGE_S  # inf disables the check
    frame_rate_hz: Annotated[Number, Field(ge=TF_MIN_RATE_HZ, le=1000)] = DEFAULT_FRAME_RATE_HZ
    topics: Topics
    # a table (topic of events) or a list of entries ([[skills]]): the errors name the kind
    skills: Optional[Annotated[Union[Annotated[SkillsTopic, Tag("table")], Annotated[list[SkillSpan], Tag("entries")]],
                               Discriminator(lambda v: "entries" if isinstance(v, list) else "table")]] = None

    @model_validator(mode="after")
    def _topics_of_the_task(self):
        if self.task == "rod-in-drawer" and self.topics.drawer is None:
            raise ValueError("topics.drawer is required for rod-in-drawer")
        if self.task != "rod-in-drawer" and self.topics.drawer is not None:
            raise ValueError(f"topics.drawer is only for rod-in-drawer (the {self.task} state has no drawer)")
        if not self.skills:
            raise ValueError("give the skills either as a topic ([skills] topic = ...) or as a list ([[skills]] "
                             "entries), exactly one of the two")
        if isinstance(self.skills, list):
            check_spans(self.task, self.skills, "skills")
        return self

    def mapping(self, source: str) -> Mapping:
        t = self.topics
        poses = tuple(PoseSource(key, p.topic, p.child_frame) for key in POSE_KEYS if (p := getattr(t, key)))
        gripper = GripperSource(t.gripper.topic, t.gripper.joints)
        on_topic = isinstance(self.skills, SkillsTopic)
        return Mapping(task=self.task, poses=poses, gripper=gripper,
                       skills_topic=self.skills.topic if on_topic else None,
                       skills=() if on_topic else tuple(self.skills), time_source=self.time,
                       max_pose_age_s=self.max_pose_age_s, frame_rate_hz=self.frame_rate_hz, source=source)


def mapping_from_dict(d: dict[str, Any], source: str = "mapping") -> Mapping:
    """The mapping a file's values declare, checked by MappingFile's schema."""
    checked = validate(MappingFile, d, source, "see docs/import-bag.md for the mapping's keys", error=MappingError)
    return checked.mapping(source)


def load_mapping(path: Path) -> Mapping:
    path = Path(path)
    if path.is_dir():
        raise MappingError(f"mapping file {path} is a directory; give the mapping's TOML file")
    if not path.is_file():
        raise MappingError(f"mapping file {path} not found")
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (ValueError, RecursionError) as e:  # TOMLDecodeError, UnicodeDecodeError, an int of > 4300 digits
        raise MappingError(f"{path} is not valid TOML: {' '.join(str(e).split())}") from None
    return mapping_from_dict(d, str(path))
