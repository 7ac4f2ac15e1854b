"""Time series read from a bag, with "latest sample at or before t" look-ups (sample and hold)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PoseSeries:
    """Poses of one mapped topic (and child frame), sorted by time."""

    label: str  # "topic" or "topic[child_frame]", for messages
    times: np.ndarray  # (N,) int64 ns
    xyz: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) x y z w

    @classmethod
    def from_samples(cls, label: str, samples: list[tuple[int, tuple, tuple]]) -> "PoseSeries":
        samples = sorted(samples, key=lambda s: s[0])  # header stamps need not arrive in order
        return cls(
            label,
            np.array([s[0] for s in samples], dtype=np.int64),
            np.array([s[1] for s in samples], dtype=np.float64).reshape(-1, 3),
            np.array([s[2] for s in samples], dtype=np.float64).reshape(-1, 4),
        )

    def index_at(self, t_ns: int) -> int:
        """Index of the latest sample at or before t_ns, or -1."""
        return int(np.searchsorted(self.times, t_ns, side="right")) - 1


@dataclass
class GripperSeries:
    """Gripper width per message, and each message's joint names and positions (for /joint_states)."""

    label: str
    times: np.ndarray  # (N,) int64 ns
    width: np.ndarray  # (N,)
    joint_names: list[tuple[str, ...]] = field(default_factory=list)
    joint_positions: list[tuple[float, ...]] = field(default_factory=list)

    @classmethod
    def from_samples(cls, label: str, samples: list[tuple[int, float, tuple[str, ...], tuple[float, ...]]]) -> "GripperSeries":
        samples = sorted(samples, key=lambda s: s[0])
        return cls(
            label,
            np.array([s[0] for s in samples], dtype=np.int64),
            np.array([s[1] for s in samples], dtype=np.float64),
            [s[2] for s in samples],
            [s[3] for s in samples],
        )

    def index_at(self, t_ns: int) -> int:
        return int(np.searchsorted(self.times, t_ns, side="right")) - 1
