"""The observed state: the one layout shared by models, MDEs, files and the planner.

A state is a flat float vector. Objects are `ee`, `rod0`, `rod1` (x, y, z, yaw
each), then the gripper width, then the drawer front position (x, y, z). In
RodInBox there is no drawer and its three entries stay 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

OBJECTS = ("ee", "rod0", "rod1")
POSE_FIELDS = ("x", "y", "z", "yaw")
STATE_FIELDS: tuple[str, ...] = (
    *(f"{o}_{f}" for o in OBJECTS for f in POSE_FIELDS),
    "gripper_width",
    "drawer_x",
    "drawer_y",
    "drawer_z",
)
STATE_DIM = len(STATE_FIELDS)
INDEX = {name: i for i, name in enumerate(STATE_FIELDS)}


def pose_slice(obj: str) -> slice:
    """Slice of an object's (x, y, z, yaw) in the state vector."""
    if obj not in OBJECTS:  # the drawer's front has a position only
        raise ValueError(f"{obj!r} has no pose; the objects with one: {', '.join(OBJECTS)}")
    i = INDEX[f"{obj}_x"]
    return slice(i, i + len(POSE_FIELDS))


EE = pose_slice("ee")
ROD0 = pose_slice("rod0")
ROD1 = pose_slice("rod1")
RODS = (ROD0, ROD1)
GRIPPER = INDEX["gripper_width"]
DRAWER = slice(INDEX["drawer_x"], INDEX["drawer_z"] + 1)
# x, y, z of the hand, the rods and the drawer front; the yaws of the hand and the rods
POSITIONS = tuple(INDEX[f"{o}_{c}"] for o in (*OBJECTS, "drawer") for c in ("x", "y", "z"))
YAWS = tuple(INDEX[f"{o}_yaw"] for o in OBJECTS)
ROD_YAWS = (INDEX["rod0_yaw"], INDEX["rod1_yaw"])


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def fold_half_turn(a: float | np.ndarray) -> float | np.ndarray:
    """Angle folded into [-pi/2, pi/2): a rod, and the gripper, look the same turned by pi."""
    return (np.asarray(a) + math.pi / 2) % math.pi - math.pi / 2


def layout() -> dict:
    """The state layout as written into every file's metadata."""
    return {"fields": list(STATE_FIELDS), "units": "m, rad", "objects": list(OBJECTS)}


@dataclass(frozen=True)
class State:
    """An immutable state. `vec` is a read-only float64 vector of STATE_DIM entries."""

    vec: np.ndarray

    def __post_init__(self) -> None:
        v = np.array(self.vec, dtype=np.float64).reshape(-1)
        if v.shape != (STATE_DIM,):
            raise ValueError(f"state needs {STATE_DIM} values, got {v.shape[0]}")
        if not np.all(np.isfinite(v)):
            raise ValueError("state has non-finite values")
        v.setflags(write=False)
        object.__setattr__(self, "vec", v)

    @classmethod
    def from_parts(cls, ee, rod0, rod1, gripper_width: float, drawer=(0.0, 0.0, 0.0)) -> "State":
        return cls(np.concatenate([ee, rod0, rod1, [gripper_width], drawer]).astype(np.float64))

    def pose(self, obj: str) -> np.ndarray:
        return self.vec[pose_slice(obj)]

    @property
    def ee(self) -> np.ndarray:
        return self.vec[EE]

    def rod(self, i: int) -> np.ndarray:
        return self.vec[RODS[i]]

    @property
    def gripper_width(self) -> float:
        return float(self.vec[GRIPPER])

    @property
    def drawer(self) -> np.ndarray:
        return self.vec[DRAWER]

    def replace(self, **fields: float) -> "State":
        v = self.vec.copy()
        for k, val in fields.items():
            v[INDEX[k]] = val
        return State(v)

    def with_vec(self, sl: slice | int, values) -> "State":
        v = self.vec.copy()
        v[sl] = values
        return State(v)

    def as_dict(self) -> dict[str, float]:
        return {k: float(x) for k, x in zip(STATE_FIELDS, self.vec)}

    def tolist(self) -> list[float]:
        return [float(x) for x in self.vec]
