"""Observed states and /tf frames from a recording's pose series (latest sample of each topic).

Yaws come from the quaternions the way the world reads them (planner.world.scene): the hand's
heading for the end effector, folded into [-pi/2, pi/2) for rods (a rod turned by pi looks the same).
"""

from __future__ import annotations

import numpy as np

from pipeline.bags.mapping import Mapping
from pipeline.bags.reader import BagData, BagError
from planner.records import Frame
from planner.state import State
from planner.world.scene import rod_yaw, yaw_of_quat

_NS = 1_000_000_000


def _t(data: BagData, t_ns: int) -> float:
    return (t_ns - data.start_ns) / _NS


def state_at(data: BagData, mapping: Mapping, t_ns: int, when: str) -> State:
    """The state from the latest sample of every mapped topic at or before t_ns.

    `when` ("the pick start") goes into the error when a topic has no sample yet or only a stale one.
    """
    def latest(series) -> int:
        i = series.index_at(t_ns)
        if i < 0:
            raise BagError(f"{data.path}: topic {series.label} has no message at or before {when} "
                           f"(t={_t(data, t_ns):.3f} s; its first is at t={_t(data, int(series.times[0])):.3f} s)")
        age = (t_ns - int(series.times[i])) / _NS
        if age > mapping.max_pose_age_s:
            raise BagError(f"{data.path}: topic {series.label}: its latest message before {when} "
                           f"(t={_t(data, t_ns):.3f} s) is {age:.3f} s old, more than max_pose_age_s="
                           f"{mapping.max_pose_age_s:g}; the topic is too sparse, or raise max_pose_age_s")
        return i

    parts: dict[str, list[float]] = {}
    for key, series in data.poses.items():
        i = latest(series)
        xyz, q = series.xyz[i], series.quat[i]
        if key == "drawer":
            parts[key] = list(xyz)
        else:
            yaw = yaw_of_quat(q) if key == "ee" else rod_yaw(q)
            parts[key] = [*xyz, yaw]
    width = float(data.gripper.width[latest(data.gripper)])
    try:
        return State.from_parts(parts["ee"], parts["rod0"], parts["rod1"], width, parts.get("drawer", (0.0, 0.0, 0.0)))
    except ValueError as e:  # NaN in a pose
        raise BagError(f"{data.path}: the state at {when} (t={_t(data, t_ns):.3f} s) is not usable: {e}") from None


def frames(data: BagData, rate_hz: float) -> list[Frame]:
    """/tf and /joint_states samples on a `rate_hz` grid, from the first time every pose topic has a sample.

    A grid point is kept only when some topic has a new sample since the previous point, so a
    sparse topic never turns into invented motion; with topics at or above `rate_hz` every point is kept.
    """
    series = list(data.poses.values()) + [data.gripper]
    first = max(int(s.times[0]) for s in series)
    last = max(int(s.times[-1]) for s in series)
    if last < first:
        return []
    step = _NS / rate_hz
    grid = first + np.round(np.arange(0, (last - first) / step + 1) * step).astype(np.int64)
    idx = {id(s): np.searchsorted(s.times, grid, side="right") - 1 for s in series}
    out: list[Frame] = []
    prev: tuple[int, ...] | None = None
    for k, g in enumerate(grid):
        now = tuple(int(idx[id(s)][k]) for s in series)
        if now == prev:
            continue
        prev = now
        poses = {
            key: (tuple(float(x) for x in s.xyz[i]), tuple(float(x) for x in s.quat[i]))
            for (key, s), i in zip(data.poses.items(), now)
        }
        j = now[-1]
        out.append(Frame(
            t=_t(data, int(g)), poses=poses,
            joint_names=tuple(data.gripper.joint_names[j]), joint_positions=tuple(data.gripper.joint_positions[j]),
        ))
    return out
