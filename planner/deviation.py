"""Model deviation: how far a predicted next state is from the observed one.

Two measures, named as recipes and tables name them:

- `paper`: |dee_xyz| + 0.5 (|drod0_xyz| + |drod1_xyz|) + |ddrawer_xyz| in metres, positions only,
  as in the original.
- `contact`: `paper` plus CONTACT_PENALTY for each rod predicted on the wrong support (what it rests
  on: floor, box floor, box rim, drawer bottom, drawer wall, chest top, hand); the appendix's future
  work (§7.4). A rod left leaning on the box rim instead of lying on the box floor is 8-12 cm of rod
  error, d_paper 0.04-0.06 m, under LiftAndDrop's tolerance of 0.08: `paper` calls that prediction
  right, `contact` calls it wrong.

Both work on single states (D,) or batches (N, D) and return a scalar array or shape (N,).
"""

from __future__ import annotations

import numpy as np

from planner import constants as C
from planner.state import DRAWER, EE, GRIPPER, ROD0, ROD1, RODS

SUPPORTS = ("floor", "box-floor", "box-rim", "drawer-bottom", "drawer-wall", "chest-top", "hand")
_S = {name: i for i, name in enumerate(SUPPORTS)}


def paper_deviation(predicted: np.ndarray, observed: np.ndarray, task: str | None = None) -> np.ndarray:
    """The paper's deviation in metres (`task` is unused: the measure is the same for both tasks)."""
    diff = np.asarray(predicted, dtype=np.float64) - np.asarray(observed, dtype=np.float64)

    def norm(sl: slice) -> np.ndarray:
        return np.linalg.norm(diff[..., sl][..., :3], axis=-1)

    return norm(EE) + 0.5 * (norm(ROD0) + norm(ROD1)) + norm(DRAWER)


# the original name: the paper's measure
deviation = paper_deviation


def _in_rect(x, y, cx, cy, hx, hy) -> np.ndarray:
    return (np.abs(x - cx) <= hx) & (np.abs(y - cy) <= hy)


def supports(states: np.ndarray, task: str) -> np.ndarray:
    """What each rod rests on, as indexes into SUPPORTS: (N, 2) for states (N, D), (2,) for (D,)."""
    s = np.asarray(states, dtype=np.float64)
    single = s.ndim == 1
    s = np.atleast_2d(s)
    out = np.empty((len(s), 2), dtype=np.int64)
    ee, closed = s[:, EE], s[:, GRIPPER] < C.W_OPEN
    dist = np.stack([np.linalg.norm(s[:, sl][:, :3] - ee[:, :3], axis=1) for sl in RODS], axis=1)
    in_hand = closed[:, None] & (dist < C.ROD_LENGTH / 2)
    in_hand &= dist == dist.min(axis=1, keepdims=True)  # one rod at most is held: the nearest
    for i, sl in enumerate(RODS):
        x, y, z = s[:, sl.start], s[:, sl.start + 1], s[:, sl.start + 2]
        on_floor = z <= C.ROD_HEIGHT / 2 + C.FLAT_Z_TOL
        if task == "rod-in-box":
            inner = _in_rect(x, y, *C.BOX_CENTER, C.BOX_INNER[0] / 2, C.BOX_INNER[1] / 2)
            flat_in = inner & (z <= C.BOX_FLOOR_THICK + C.ROD_HEIGHT / 2 + C.FLAT_Z_TOL)
            sup = np.where(flat_in, _S["box-floor"], np.where(on_floor & ~inner, _S["floor"], _S["box-rim"]))
        else:
            fx, fy = s[:, DRAWER.start], s[:, DRAWER.start + 1]
            y0, y1 = fy + C.DRAWER_WALL / 2, fy + C.DRAWER_LENGTH - C.DRAWER_WALL / 2
            inner = _in_rect(x, y, fx, (y0 + y1) / 2, C.DRAWER_INNER_X / 2, (y1 - y0) / 2)
            flat_in = inner & (z <= C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2 + C.FLAT_Z_TOL)
            chest = _in_rect(x, y, C.CHEST_CENTER_X, C.CHEST_FRONT_Y + C.CHEST_DEPTH / 2,
                             C.CHEST_INNER_HALF_X + C.CHEST_WALL, C.CHEST_DEPTH / 2)
            on_top = chest & (np.abs(z - (C.CHEST_HEIGHT + C.ROD_HEIGHT / 2)) <= C.FLAT_Z_TOL)
            sup = np.where(flat_in, _S["drawer-bottom"], np.where(
                on_top, _S["chest-top"], np.where(on_floor & ~inner, _S["floor"], _S["drawer-wall"])))
        out[:, i] = np.where(in_hand[:, i], _S["hand"], sup)
    return out[0] if single else out


def contact_mismatches(predicted: np.ndarray, observed: np.ndarray, task: str) -> np.ndarray:
    """How many rods (0, 1 or 2) a prediction puts on another support than the observation shows."""
    return (supports(predicted, task) != supports(observed, task)).sum(axis=-1)


def with_contact_penalty(paper: np.ndarray | float, mismatches: np.ndarray | int) -> np.ndarray | float:
    """The contact-aware deviation from its parts: the paper deviation and the rods on the wrong support."""
    return paper + C.CONTACT_PENALTY * mismatches


def contact_deviation(predicted: np.ndarray, observed: np.ndarray, task: str) -> np.ndarray:
    return with_contact_penalty(paper_deviation(predicted, observed), contact_mismatches(predicted, observed, task))


DEVIATIONS = {"paper": paper_deviation, "contact": contact_deviation}
assert tuple(DEVIATIONS) == C.DEVIATIONS


def tolerance(task: str, skill: str) -> float:
    """The deviation at which a model's prediction counts as wrong for a task's skill (Table 5)."""
    return float(C.DMAX[task][skill])


def wrong(predicted: np.ndarray, observed: np.ndarray, task: str, skill: str) -> np.ndarray:
    """The judge: a prediction is wrong when it puts a rod on the wrong support or its paper
    deviation reaches the task's tolerance (i.e. its contact-aware deviation reaches it)."""
    return contact_deviation(predicted, observed, task) >= tolerance(task, skill)
