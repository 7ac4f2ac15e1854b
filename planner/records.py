"""Typed records of what happens in an episode: what the world did and what each model predicted.

These are the in-memory form of an episode; `pipeline.runs` writes them to
MCAP and reads them back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Frame:
    """One sample of the world during execution (for /tf and /joint_states)."""

    t: float  # simulated seconds since the episode's start
    poses: dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]
    # frame name -> (xyz, quaternion xyzw), all in frame `world`
    joint_names: tuple[str, ...]
    joint_positions: tuple[float, ...]
    joint_velocities: tuple[float, ...] = ()


@dataclass
class ModelPrediction:
    model: str
    predicted: np.ndarray  # predicted next state (STATE_DIM)
    deviation: float  # against the observed next state, metres
    compute_time_s: float


@dataclass
class Transition:
    index: int
    skill: str
    params: np.ndarray
    state_before: np.ndarray  # observed
    state_after: np.ndarray  # observed
    terminated: bool
    exec_time_s: float  # simulated execution time of the skill
    t_start: float  # simulated time at the skill's start
    t_end: float
    predictions: list[ModelPrediction] = field(default_factory=list)
    true_before: np.ndarray | None = None  # ground truth, for analysis only
    true_after: np.ndarray | None = None


@dataclass
class PlanStep:
    skill: str
    params: np.ndarray
    model: str  # model that predicted this step during search
    predicted: np.ndarray  # the search's predicted state after the step


@dataclass
class PlanRecord:
    method: str
    plan_found: bool
    steps: list[PlanStep]
    stats: dict  # planner statistics (JSON-serialisable)
