"""The ROS 2 type store of episode files: ROS 2 Humble's types plus this project's `mde_msgs`.

The project's types live as `.msg` text in `msgs/` so that the definitions any ROS 2 tool
sees (embedded in every MCAP schema) are the same text a ROS 2 package would build from.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

MSG_DIR = Path(__file__).with_name("msgs")
PACKAGE = "mde_msgs"

MODEL_PREDICTION = f"{PACKAGE}/msg/ModelPrediction"
TRANSITION = f"{PACKAGE}/msg/Transition"
PLAN_STEP = f"{PACKAGE}/msg/PlanStep"
PLAN = f"{PACKAGE}/msg/Plan"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
JOINT_STATE = "sensor_msgs/msg/JointState"


def project_msg_files() -> dict[str, Path]:
    """Full type name -> .msg file, for every definition shipped in `msgs/`."""
    return {f"{PACKAGE}/msg/{p.stem}": p for p in sorted(MSG_DIR.glob("*.msg"))}


@cache
def typestore() -> Typestore:
    """The process-wide type store (Humble + mde_msgs); built once because parsing costs ms."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, path in project_msg_files().items():
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
    store.register(types)
    return store


@cache
def msgdef(typename: str) -> str:
    """Concatenated ROS 2 message definition (main type, then `MSG:` dependencies).

    `ros_version=2` matters: the default (1) renders builtin_interfaces/Time as ROS 1 `time`,
    which ROS 2 readers reject.
    """
    text, _digest = typestore().generate_msgdef(typename, ros_version=2)
    return text
