"""Reading the mapped topics of a robot recording (ROS 1 .bag, rosbag2 folder, or .mcap) with AnyReader.

One pass over the mapped topics fills pose series, the gripper series and the raw skill events.
Every problem (unreadable bag, a mapped topic missing, of the wrong type, without messages, a TF
child frame never published) is a `BagError` naming the bag and the topic.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from pydantic import BaseModel, ConfigDict, ValidationError
from rosbags.highlevel import AnyReader

from pipeline.bags.export_record import exported_episode_digests
from pipeline.bags.mapping import GRIPPER_KEY, Mapping
from pipeline.bags.series import GripperSeries, PoseSeries
from pipeline.runs import typestore as tsm
from planner.errors import UserError
from planner.schema import Number, Str, one_of, refusal
from planner.world.scene import JOINT_NAMES

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
TF_MESSAGE = tsm.TF_MESSAGE
POSE_TYPES = (POSE_STAMPED, TRANSFORM_STAMPED, TF_MESSAGE)
JOINT_STATE = tsm.JOINT_STATE
FLOAT_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float32")
GRIPPER_TYPES = (JOINT_STATE, *FLOAT_TYPES)
STRING = "std_msgs/msg/String"
EVENT_TYPES = (STRING, tsm.TRANSITION)  # JSON skill events, or this project's own transitions
FINGER_JOINT_NAMES = JOINT_NAMES[-2:]  # the Panda's width is the sum of its two finger joints


class BagError(UserError):
    """A recording that does not match its mapping, or cannot be read."""


@dataclass(frozen=True)
class RawEvent:
    """A message of the skills topic, decoded but not yet paired into skills."""

    t_ns: int
    payload: Any  # str (JSON text) for String topics, the message for Transition topics
    msgtype: str


@dataclass
class BagData:
    path: Path
    kind: str  # rosbag1 | rosbag2 | mcap
    start_ns: int  # time origin of the episode: the earliest message or stamp read
    poses: dict[str, PoseSeries]
    gripper: GripperSeries
    events: list[RawEvent] = field(default_factory=list)
    skills_label: str = ""
    exported_sha256: tuple[str, ...] = ()  # the episode files a folder written by `pipe export-bag` holds


def bag_kind(path: Path) -> str:
    if path.is_dir():
        return "rosbag2"
    return {".bag": "rosbag1", ".mcap": "mcap", ".db3": "rosbag2"}.get(path.suffix.lower(), "unknown")


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _one_line(e: BaseException) -> str:
    return " ".join(f"{type(e).__name__}: {e}".split())


# What rosbags says of a recording that was never closed (the recorder killed, the robot's power cut),
# and the tool that rebuilds its index so that it can be read.
CUT_SHORT = (
    (("Bag index looks damaged", "Header could not be read"), "rosbag reindex FILE.bag"),
    (("File end magic is invalid", "Truncated record"), "mcap recover FILE.mcap -o FIXED.mcap, or ros2 bag reindex "
                                                        "for a rosbag2 folder"),
)
# sqlite's words for a rosbag2 database with damaged pages (a recorder killed mid-write with the
# default in-memory journal, a disk error) or none of its tables (killed before its first write).
DAMAGED_DATABASE = (("database disk image is malformed", "file is not a database", "database missing tables"),
                    "sqlite3's .recover into a new folder, then ros2 bag reindex on that folder")


def _unreadable(path: Path, e: BaseException) -> str:
    why = _one_line(e)
    for signs, tool in CUT_SHORT:
        if any(sign in why for sign in signs):
            return (f"{path}: the recording is cut short or its index is damaged, as when a recorder is stopped "
                    f"before it closes the file ({why}); rebuild it ({tool}) and import the result")
    signs, tool = DAMAGED_DATABASE
    if any(sign in why for sign in signs):
        return (f"{path}: the rosbag2 database is damaged or empty ({why}); recover what it holds ({tool}) "
                f"and import the result")
    return f"{path}: cannot read it as a ROS 1 bag, rosbag2 folder or ROS 2 MCAP ({why})"


def _folder_without_metadata(path: Path) -> str | None:
    """rosbag2 writes metadata.yaml when the recording closes: a folder of storage files without it is a
    recording whose recorder was stopped; a folder without either is no recording."""
    if not path.is_dir() or (path / "metadata.yaml").is_file():
        return None
    files = sorted(p.name for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    if not files:
        return f"{path}: not a recording (a folder without metadata.yaml or .db3/.mcap files); give a rosbag2 folder"
    return (f"{path}: a rosbag2 folder without metadata.yaml ({', '.join(files)}), as a recorder stopped before "
            f"it closes the bag leaves it; rebuild it (ros2 bag reindex {path}; a cut .mcap first needs mcap "
            "recover) and import the result")


@dataclass
class _Wanted:
    """What the mapping needs from one topic."""

    topic: str
    msgtype: str
    pose_keys: list[str] = field(default_factory=list)
    gripper: bool = False
    skills: bool = False


def _check_topics(path: Path, reader: AnyReader, mapping: Mapping) -> dict[str, _Wanted]:
    topics = reader.topics
    wanted: dict[str, _Wanted] = {}

    def need(topic: str, what: str, allowed: tuple[str, ...]) -> _Wanted:
        if topic not in topics:
            have = ", ".join(sorted(topics)) or "none"
            raise BagError(f"{path}: mapped topic {topic} ({what}) is not in the bag (its topics: {have})")
        msgtype = topics[topic].msgtype
        if msgtype not in allowed:
            raise BagError(f"{path}: topic {topic} ({what}) has type {msgtype}; expected {' or '.join(allowed)}")
        if not topics[topic].msgcount:
            raise BagError(f"{path}: topic {topic} ({what}) has no messages")
        return wanted.setdefault(topic, _Wanted(topic, msgtype))

    for p in mapping.poses:
        w = need(p.topic, p.key, POSE_TYPES)
        if w.msgtype == TF_MESSAGE and p.child_frame is None:
            raise BagError(f"{path}: topic {p.topic} ({p.key}) is a {TF_MESSAGE}; give child_frame for "
                           f"topics.{p.key} in the mapping")
        w.pose_keys.append(p.key)
    need(mapping.gripper.topic, GRIPPER_KEY, GRIPPER_TYPES).gripper = True
    if mapping.skills_topic is not None:
        need(mapping.skills_topic, "skills", EVENT_TYPES).skills = True
    return wanted


class _Collector:
    """Dispatches each decoded message to the series that use its topic."""

    def __init__(self, path: Path, mapping: Mapping, wanted: dict[str, _Wanted], start_ns: int) -> None:
        self.path, self.mapping, self.wanted, self.start_ns = path, mapping, wanted, start_ns
        self.header_time = mapping.time_source == "header"
        self.poses: dict[str, list] = {p.key: [] for p in mapping.poses}
        self.gripper: list = []
        self.events: list[RawEvent] = []
        self.joints = mapping.gripper.joints

    def _time(self, log_ns: int, header: Any | None) -> int:
        return _stamp_ns(header.stamp) if self.header_time and header is not None else log_ns

    def add(self, w: _Wanted, log_ns: int, msg: Any) -> None:
        for key in w.pose_keys:
            self._add_pose(w, key, log_ns, msg)
        if w.gripper:
            self._add_gripper(w, log_ns, msg)
        if w.skills:
            payload = msg.data if w.msgtype == STRING else msg
            header = getattr(msg, "header", None)
            self.events.append(RawEvent(self._time(log_ns, header), payload, w.msgtype))

    def _add_pose(self, w: _Wanted, key: str, log_ns: int, msg: Any) -> None:
        if w.msgtype == POSE_STAMPED:
            p, q = msg.pose.position, msg.pose.orientation
            self.poses[key].append((self._time(log_ns, msg.header), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))
            return
        transforms = [msg] if w.msgtype == TRANSFORM_STAMPED else msg.transforms
        child = self.mapping.pose(key).child_frame
        for ts in transforms:
            if child is not None and ts.child_frame_id.lstrip("/") != child.lstrip("/"):
                continue
            p, q = ts.transform.translation, ts.transform.rotation
            self.poses[key].append((self._time(log_ns, ts.header), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))

    def _add_gripper(self, w: _Wanted, log_ns: int, msg: Any) -> None:
        if w.msgtype in FLOAT_TYPES:
            width = float(msg.data)
            self.gripper.append((log_ns, width, FINGER_JOINT_NAMES, (width / 2, width / 2)))
            return
        names = tuple(msg.name)
        positions = tuple(float(x) for x in msg.position)
        joints = self.joints or FINGER_JOINT_NAMES
        missing = [j for j in joints if j not in names]
        if missing or len(positions) != len(names):
            t = (log_ns - self.start_ns) * 1e-9
            raise BagError(
                f"{self.path}: topic {w.topic} (gripper) message at t={t:.3f} s lacks the position of joint "
                f"{(missing or ['?'])[0]} (it has {', '.join(names) or 'no joints'}); set topics.gripper.joints"
            )
        width = sum(positions[names.index(j)] for j in joints)
        self.gripper.append((self._time(log_ns, msg.header), width, names, positions))


def read_bag(path: Path, mapping: Mapping) -> BagData:
    """The mapped topics of one recording as time series, or a BagError naming what is wrong."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} not found")
    if (why := _folder_without_metadata(path)) is not None:
        raise BagError(why)
    try:
        reader = AnyReader([path], default_typestore=tsm.typestore())
        reader.open()
    except Exception as e:  # rosbags raises its own error per format, plus OSError/KeyError
        raise BagError(_unreadable(path, e)) from None
    try:
        wanted = _check_topics(path, reader, mapping)
        start_ns = int(reader.start_time)
        col = _Collector(path, mapping, wanted, start_ns)
        connections = [c for c in reader.connections if c.topic in wanted]
        for conn, log_ns, raw in reader.messages(connections=connections):
            w = wanted[conn.topic]
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as e:
                raise BagError(f"{path}: topic {conn.topic}: a message at {log_ns} ns does not deserialise "
                               f"({_one_line(e)})") from None
            col.add(w, log_ns, msg)
    except BagError:
        raise
    except Exception as e:  # a damaged chunk surfaces while iterating
        raise BagError(f"{path}: reading messages failed ({_one_line(e)})") from None
    finally:
        reader.close()
    poses = {}
    for p in mapping.poses:
        label = p.topic if p.child_frame is None else f"{p.topic}[{p.child_frame}]"
        if not col.poses[p.key]:
            raise BagError(f"{path}: topic {p.topic} ({p.key}) never has a transform with child frame {p.child_frame!r}")
        poses[p.key] = PoseSeries.from_samples(label, col.poses[p.key])
    gripper = GripperSeries.from_samples(mapping.gripper.topic, col.gripper)
    earliest = min([start_ns, *(int(s.times[0]) for s in poses.values()), int(gripper.times[0]),
                    *(e.t_ns for e in col.events)])
    return BagData(path, bag_kind(path), earliest, poses, gripper, col.events, mapping.skills_topic or "",
                   exported_episode_digests(path))


class SkillEvent(BaseModel):
    """A skill event of a String topic (docs/import-bag.md): the keys the import reads are declared;
    others a robot logs beside them are kept, never read."""

    model_config = ConfigDict(extra="allow", frozen=True)

    event: one_of(("start", "end"), "skill event")
    skill: Optional[Str] = None  # on the start event, and on the end event to pair them when given
    params: Optional[list[Number]] = None  # on the start event (or on the end event)


def parse_json_event(path: Path, topic: str, ev: RawEvent, t: float) -> SkillEvent:
    """A skill event of a String topic: {"event": "start"|"end", "skill": ..., "params": [...]}; `t`:
    its time in seconds since the recording's start, for messages."""
    text = str(ev.payload)[:60]
    try:
        d = json.loads(ev.payload)
    except (TypeError, ValueError, RecursionError):
        d = None
    if not isinstance(d, dict):
        raise BagError(f"{path}: topic {topic}: message {text!r} is not a skill event "
                       '(JSON {"event": "start"|"end", "skill": ..., "params": [...]})')
    try:
        return SkillEvent.model_validate(d)
    except ValidationError as e:
        raise BagError(f"{path}: topic {topic}: skill event at t={t:.3f} s ({text!r}): {refusal(e)}") from None
