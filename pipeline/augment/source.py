"""What the augment stage consumes: episodes of transitions, flattened into rows per (skill, model).

The collect stage hands over `EpisodeTransitions`; every transition gives one row
for each model it has a prediction for, labelled with that prediction's deviation.
Validation happens here, once, so later steps can trust the arrays.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from pipeline.runs.content import transition_problems
from planner.constants import TASKS
from planner.deviation import DEVIATIONS
from planner.deviation import wrong as judge_wrong
from planner.errors import UserError
from planner.records import Transition


class DatasetError(UserError):
    """The transitions cannot make a dataset (too few episodes, bad values, ...)."""


@dataclass
class EpisodeTransitions:
    """One episode's executed transitions, as read back from its recording."""

    episode: str
    task: str
    transitions: list[Transition] = field(default_factory=list)


@dataclass
class PairRows:
    """Rows of one (skill, model) pair as parallel arrays (state kept so features can be recomputed)."""

    states: np.ndarray  # (N, STATE_DIM) observed state before the skill
    params: np.ndarray  # (N, n_params)
    deviation: np.ndarray  # (N,) metres, of the dataset's deviation measure
    wrong: np.ndarray  # (N,) bool: the judge's verdict on the prediction (planner.deviation.wrong)
    episode: np.ndarray  # (N,) object: source episode id
    transition: np.ndarray  # (N,) int64: transition index in its episode
    task: np.ndarray  # (N,) object
    augmentation: np.ndarray  # (N,) object: none / swap / noise

    def __len__(self) -> int:
        return int(self.deviation.shape[0])

    def take(self, mask_or_index: np.ndarray) -> "PairRows":
        return PairRows(
            self.states[mask_or_index],
            self.params[mask_or_index],
            self.deviation[mask_or_index],
            self.wrong[mask_or_index],
            self.episode[mask_or_index],
            self.transition[mask_or_index],
            self.task[mask_or_index],
            self.augmentation[mask_or_index],
        )

    @staticmethod
    def concat(parts: list["PairRows"]) -> "PairRows":
        return PairRows(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))


_FIELDS = ("states", "params", "deviation", "wrong", "episode", "transition", "task", "augmentation")


def _check_episode(ep: EpisodeTransitions) -> None:
    if not isinstance(ep.episode, str) or not ep.episode:
        raise DatasetError(f"episode id must be a non-empty string, got {ep.episode!r}")
    if ep.task not in TASKS:
        raise DatasetError(f"episode {ep.episode}: unknown task {ep.task!r} (expected one of {', '.join(TASKS)})")


def _check_transition(ep: str, t: Transition) -> tuple[np.ndarray, np.ndarray]:
    """The transition's state and parameters; the first problem doctor would report is refused."""
    for problem in transition_problems(t):
        raise DatasetError(f"episode {ep}, transition {t.index}: {problem}")
    return (np.asarray(t.state_before, dtype=np.float64).reshape(-1),
            np.asarray(t.params, dtype=np.float64).reshape(-1))


def collect_rows(episodes: Iterable[EpisodeTransitions], deviation: str = "paper"
                 ) -> tuple[dict[tuple[str, str], PairRows], dict[str, str]]:
    """Flatten episodes into rows per (skill, model); also return episode -> task for all episodes.

    Each row is labelled with the named deviation measure (`planner.deviation.DEVIATIONS`) of the
    model's recorded prediction against the observed next state, and with the judge's verdict.
    Rows are ordered by (episode id, transition index), so the result does not depend on the order
    the episodes arrive in.
    """
    measure = DEVIATIONS[deviation]
    episodes = sorted(episodes, key=lambda e: e.episode)
    tasks: dict[str, str] = {}
    buckets: dict[tuple[str, str], list[tuple]] = {}
    for ep in episodes:
        _check_episode(ep)
        if ep.episode in tasks:
            raise DatasetError(f"episode {ep.episode} appears twice; episode ids must be unique")
        tasks[ep.episode] = ep.task
        seen_idx: set[int] = set()
        for t in sorted(ep.transitions, key=lambda t: t.index):
            if t.index in seen_idx:
                raise DatasetError(f"episode {ep.episode}: transition index {t.index} appears twice")
            seen_idx.add(t.index)
            state, params = _check_transition(ep.episode, t)
            after = np.asarray(t.state_after, dtype=np.float64).reshape(-1)
            for p in t.predictions:
                pred = np.asarray(p.predicted, dtype=np.float64).reshape(-1)
                label = float(measure(pred, after, ep.task))
                bad = bool(judge_wrong(pred, after, ep.task, t.skill))
                buckets.setdefault((t.skill, p.model), []).append(
                    (state, params, label, bad, ep.episode, int(t.index), ep.task))
    rows = {}
    for pair, items in sorted(buckets.items()):
        n = len(items)
        rows[pair] = PairRows(
            states=np.stack([i[0] for i in items]),
            params=np.stack([i[1] for i in items]),
            deviation=np.array([i[2] for i in items], dtype=np.float64),
            wrong=np.array([i[3] for i in items], dtype=bool),
            episode=np.array([i[4] for i in items], dtype=object),
            transition=np.array([i[5] for i in items], dtype=np.int64),
            task=np.array([i[6] for i in items], dtype=object),
            augmentation=np.full(n, "none", dtype=object),
        )
    return rows, tasks
