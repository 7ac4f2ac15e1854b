"""Shapes and colours of the recording: the Panda's collision meshes, rods, box, chest and drawer.

Geometry comes from planner.world.scene and planner.constants (the one source the world uses);
the Panda meshes are pybullet_data's collision OBJs (444 KB for all links), logged once as
static assets under the link entities that /tf moves.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np

from planner import constants as C
from planner.world.scene import LINK_FRAMES, PANDA_URDF, box_walls, chest_walls, drawer_parts

ROD_COLORS = ((204, 76, 51), (204, 178, 51))  # as the world's visual rods
BOX_COLOR = (150, 110, 70)
CHEST_COLOR = (140, 140, 150)
DRAWER_COLOR = (190, 150, 100)
ROBOT_COLOR = (230, 230, 235)
OBSERVED_COLOR = (20, 20, 20)
GHOST_ALPHA = 90
MODEL_COLORS = {
    "simulator": (31, 119, 180),
    "analytical-pick-place": (255, 127, 14),
    "analytical-drawer": (44, 160, 44),
}
DMAX_COLOR = (120, 120, 120)
ANCHOR_COLOR = (214, 39, 40)  # the planner's anchor queue (its other queues are named after their model)


def model_color(model: str, alpha: int = 255) -> tuple[int, int, int, int]:
    return (*MODEL_COLORS.get(model, (127, 127, 127)), alpha)


def queue_color(queue: str) -> tuple[int, int, int, int]:
    """A search node's colour: its queue's (anchor, or a model's queue)."""
    return (*ANCHOR_COLOR, 255) if queue == "anchor" else model_color(queue)


def yaw_quat(yaw: float) -> list[float]:
    """Quaternion (x y z w) of a rotation by yaw about z (rods lie flat; the drawer only slides)."""
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def box_parts_world() -> tuple[np.ndarray, np.ndarray]:
    """(half sizes, centres) of the box walls relative to the box frame (centre on the floor)."""
    return _arrays(box_walls())


def box_origin() -> list[float]:
    return [C.BOX_CENTER[0], C.BOX_CENTER[1], 0.0]


def chest_parts_world() -> tuple[np.ndarray, np.ndarray]:
    return _arrays(chest_walls())


def drawer_parts_local() -> tuple[np.ndarray, np.ndarray]:
    """(half sizes, centres) of the drawer relative to its front panel's centre (the state's drawer point)."""
    return _arrays(drawer_parts())


def _arrays(parts) -> tuple[np.ndarray, np.ndarray]:
    half = np.array([h for h, _ in parts], dtype=np.float64)
    centre = np.array([c for _, c in parts], dtype=np.float64)
    return half, centre


def panda_meshes() -> dict[str, tuple[Path, list[float] | None]]:
    """/tf frame -> (collision OBJ, extra rotation of the mesh in its link frame or None)."""
    import pybullet_data

    root = Path(pybullet_data.getDataPath()) / Path(PANDA_URDF).parent / "meshes" / "collision"
    out: dict[str, tuple[Path, list[float] | None]] = {}
    for name in LINK_FRAMES:
        if name.startswith("panda_link"):
            out[name] = (root / f"link{name.removeprefix('panda_link')}.obj", None)
    out["panda_hand"] = (root / "hand.obj", None)
    out["panda_leftfinger"] = (root / "finger.obj", None)
    out["panda_rightfinger"] = (root / "finger.obj", yaw_quat(math.pi))  # the URDF turns it by pi about z
    return {k: v for k, v in out.items() if v[0].is_file()}


@cache
def panda_meshes_cached() -> dict[str, tuple[Path, list[float] | None]]:
    return panda_meshes()
