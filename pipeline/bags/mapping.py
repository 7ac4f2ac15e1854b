"""The TOML mapping of `pipe import-bag`: which bag topics hold the state and the executed skills.

Everything a user can get wrong is checked here, before any bag is opened, and reported as one
`MappingError` line naming the key. The format is documented in docs/import-bag.md.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pipeline.runs.format import TF_MIN_RATE_HZ
from planner.constants import TASK_SKILLS
from planner.errors import UserError
from planner.schema import is_number
from planner.skills import check_params
from planner.tasks import Task
from planner.world.world import RECORD_HZ

POSE_KEYS = ("ee", "rod0", "rod1", "drawer")
GRIPPER_KEY = "gripper"
TIME_SOURCES = ("log", "header")
# A run's /tf is sampled at >= TF_MIN_RATE_HZ (the episode file contract); by default an import samples
# the robot's poses at the rate the world records.
DEFAULT_FRAME_RATE_HZ = RECORD_HZ
DEFAULT_MAX_POSE_AGE_S = 1.0
_TOP_KEYS = {"task", "time", "max_pose_age_s", "frame_rate_hz", "topics", "skills"}


class MappingError(UserError):
    """A mapping file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class PoseSource:
    """A pose topic: PoseStamped / TransformStamped, or a TFMessage topic plus the child frame to take."""

    key: str  # ee | rod0 | rod1 | drawer
    topic: str
    child_frame: str | None = None

    def __post_init__(self) -> None:
        if self.key not in POSE_KEYS:
            raise MappingError(f"unknown pose key {self.key!r}; use {', '.join(POSE_KEYS)}")
        _check_topic(f"topics.{self.key}", self.topic)
        if self.child_frame is not None and (not isinstance(self.child_frame, str) or not self.child_frame):
            raise MappingError(f"topics.{self.key}.child_frame must be a non-empty string")


@dataclass(frozen=True)
class GripperSource:
    """Gripper width: a JointState topic (the named joints' positions are summed) or a Float64 topic."""

    topic: str
    joints: tuple[str, ...] | None = None  # None: the Panda's two finger joints

    def __post_init__(self) -> None:
        _check_topic(f"topics.{GRIPPER_KEY}", self.topic)
        if self.joints is not None and (
            not self.joints or not all(isinstance(j, str) and j for j in self.joints)
        ):
            raise MappingError(f"topics.{GRIPPER_KEY}.joints must be a non-empty list of joint names")


@dataclass(frozen=True)
class SkillSpan:
    """One executed skill: name, parameters, and its start and end in seconds since the bag's start."""

    skill: str
    params: tuple[float, ...]
    t_start: float
    t_end: float

    def __post_init__(self) -> None:
        check_params(self.skill, self.params)  # SkillError (a UserError) names skill and count
        if not (math.isfinite(self.t_start) and math.isfinite(self.t_end)):
            raise MappingError(f"{self.skill}: t_start and t_end must be finite numbers of seconds")
        if self.t_start < 0 or self.t_end <= self.t_start:
            raise MappingError(
                f"{self.skill}: needs 0 <= t_start < t_end, got t_start={self.t_start}, t_end={self.t_end}"
            )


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

    def __post_init__(self) -> None:
        Task(self.task)  # TaskError names the choices
        keys = [p.key for p in self.poses]
        needed = ["ee", "rod0", "rod1"] + (["drawer"] if self.task == "rod-in-drawer" else [])
        missing = [k for k in needed if k not in keys]
        if missing:
            raise MappingError(f"{self._where}: topics.{missing[0]} is required for {self.task}")
        if "drawer" in keys and self.task != "rod-in-drawer":
            raise MappingError(f"{self._where}: topics.drawer is only for rod-in-drawer (the {self.task} state has no drawer)")
        if len(set(keys)) != len(keys):
            raise MappingError(f"{self._where}: a pose key is given twice")
        if (self.skills_topic is None) == (not self.skills):
            raise MappingError(
                f"{self._where}: give the skills either as a topic ([skills] topic = ...) or as a list "
                "([[skills]] entries), exactly one of the two"
            )
        if self.skills_topic is not None:
            _check_topic("skills.topic", self.skills_topic)
        check_spans(self.task, self.skills, self._where)
        if self.time_source not in TIME_SOURCES:
            raise MappingError(f"{self._where}: time must be one of {', '.join(TIME_SOURCES)}, got {self.time_source!r}")
        if not (is_number(self.max_pose_age_s, finite=False) and self.max_pose_age_s > 0):
            raise MappingError(f"{self._where}: max_pose_age_s must be a positive number of seconds (inf disables the "
                               f"check), got {self.max_pose_age_s!r}")
        if not is_number(self.frame_rate_hz, TF_MIN_RATE_HZ, 1000):
            raise MappingError(f"{self._where}: frame_rate_hz must be a number of Hz between {TF_MIN_RATE_HZ:g} and "
                               f"1000, got {self.frame_rate_hz!r}")

    @property
    def _where(self) -> str:
        return self.source or "mapping"

    def pose(self, key: str) -> PoseSource | None:
        return next((p for p in self.poses if p.key == key), None)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, written into every imported episode's metadata."""
        d = asdict(self)
        d.pop("source")
        if math.isinf(self.max_pose_age_s):
            d["max_pose_age_s"] = None  # JSON has no inf
        return d


# --------------------------------------------------------------------------- parsing


def _check_topic(key: str, topic: Any) -> None:
    if not isinstance(topic, str) or not topic.strip():
        raise MappingError(f"{key} must be a topic name (a non-empty string)")


def _unknown(where: str, table: dict, allowed: set[str]) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise MappingError(f"{where}: unknown key {extra[0]!r} (allowed: {', '.join(sorted(allowed))})")


def _pose_source(where: str, key: str, value: Any) -> PoseSource:
    if isinstance(value, str):
        return PoseSource(key, value)
    if isinstance(value, dict):
        _unknown(f"{where}: topics.{key}", value, {"topic", "child_frame"})
        if "topic" not in value:
            raise MappingError(f"{where}: topics.{key} needs a topic")
        return PoseSource(key, value["topic"], value.get("child_frame"))
    raise MappingError(f"{where}: topics.{key} must be a topic name or a table {{topic, child_frame}}")


def _gripper_source(where: str, value: Any) -> GripperSource:
    if isinstance(value, str):
        return GripperSource(value)
    if isinstance(value, dict):
        _unknown(f"{where}: topics.{GRIPPER_KEY}", value, {"topic", "joints"})
        if "topic" not in value:
            raise MappingError(f"{where}: topics.{GRIPPER_KEY} needs a topic")
        joints = value.get("joints")
        if joints is not None and not isinstance(joints, list):
            raise MappingError(f"{where}: topics.{GRIPPER_KEY}.joints must be a list of joint names")
        return GripperSource(value["topic"], None if joints is None else tuple(joints))
    raise MappingError(f"{where}: topics.{GRIPPER_KEY} must be a topic name or a table {{topic, joints}}")


def _span(where: str, i: int, entry: Any) -> SkillSpan:
    if not isinstance(entry, dict):
        raise MappingError(f"{where}: skills[{i}] must be a table {{skill, params, t_start, t_end}}")
    _unknown(f"{where}: skills[{i}]", entry, {"skill", "params", "t_start", "t_end"})
    missing = [k for k in ("skill", "params", "t_start", "t_end") if k not in entry]
    if missing:
        raise MappingError(f"{where}: skills[{i}] needs {missing[0]}")
    params = entry["params"]
    if not isinstance(params, list) or not all(is_number(x) for x in params):
        raise MappingError(f"{where}: skills[{i}].params must be a list of finite numbers")
    for key in ("t_start", "t_end"):
        if not is_number(entry[key]):
            raise MappingError(f"{where}: skills[{i}].{key} must be a number of seconds, got {entry[key]!r}")
    if not isinstance(entry["skill"], str):
        raise MappingError(f"{where}: skills[{i}].skill must be a skill name, got {entry['skill']!r}")
    return SkillSpan(entry["skill"], tuple(float(x) for x in params), float(entry["t_start"]), float(entry["t_end"]))


def mapping_from_dict(d: dict[str, Any], source: str = "mapping") -> Mapping:
    _unknown(source, d, _TOP_KEYS)
    if "task" not in d:
        raise MappingError(f"{source}: task is required (rod-in-box or rod-in-drawer)")
    topics = d.get("topics")
    if not isinstance(topics, dict):
        raise MappingError(f"{source}: a [topics] table is required (ee, rod0, rod1, gripper, drawer)")
    _unknown(f"{source}: [topics]", topics, {*POSE_KEYS, GRIPPER_KEY})
    if GRIPPER_KEY not in topics:
        raise MappingError(f"{source}: topics.{GRIPPER_KEY} is required (a JointState or Float64 topic)")
    poses = tuple(_pose_source(source, k, topics[k]) for k in POSE_KEYS if k in topics)
    skills = d.get("skills")
    skills_topic, spans = None, ()
    if isinstance(skills, dict):
        _unknown(f"{source}: [skills]", skills, {"topic"})
        skills_topic = skills.get("topic")
        if skills_topic is None:
            raise MappingError(f"{source}: [skills] needs a topic")
    elif isinstance(skills, list):
        spans = tuple(_span(source, i, e) for i, e in enumerate(skills))
    elif skills is not None:
        raise MappingError(f"{source}: skills must be a table with a topic or a list of [[skills]] entries")
    return Mapping(
        task=str(d["task"]),
        poses=poses,
        gripper=_gripper_source(source, topics[GRIPPER_KEY]),
        skills_topic=skills_topic,
        skills=spans,
        time_source=str(d.get("time", "log")),
        max_pose_age_s=d.get("max_pose_age_s", DEFAULT_MAX_POSE_AGE_S),
        frame_rate_hz=d.get("frame_rate_hz", DEFAULT_FRAME_RATE_HZ),
        source=source,
    )


def load_mapping(path: Path) -> Mapping:
    path = Path(path)
    if not path.is_file():
        raise MappingError(f"mapping file {path} not found")
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (ValueError, RecursionError) as e:  # TOMLDecodeError, UnicodeDecodeError, an int of > 4300 digits
        raise MappingError(f"{path} is not valid TOML: {' '.join(str(e).split())}") from None
    return mapping_from_dict(d, str(path))
