"""Leak-free train/val/test split by episode, made before any augmentation.

Test takes TEST_FRACTION of the episodes, then val takes VAL_FRACTION of the
rest; both get at least one episode. The split is stratified by task (each task
with at least MIN_EPISODES episodes is split on its own, the rest join the
largest task's stratum), so that a skill seen in one task only (OpenDrawer)
still gets val and test episodes. Episode ids are sorted before shuffling with a
SeedSequence-seeded Generator, so input order never changes the result.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.augment.source import DatasetError
from pipeline.runs.schemas import SPLITS
from planner.constants import TEST_FRACTION, VAL_FRACTION

MIN_EPISODES = 3  # one each for train, val and test

__all__ = ["DatasetError", "MIN_EPISODES", "SPLITS", "Split", "extend_split", "split_counts", "split_episodes",
           "episode_splits"]


@dataclass(frozen=True)
class Split:
    """Episode ids per split, each tuple sorted."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]

    def of(self) -> dict[str, str]:
        """episode id -> split name."""
        return episode_splits(self.as_dict())

    def as_dict(self) -> dict[str, list[str]]:
        return {name: list(getattr(self, name)) for name in SPLITS}


def episode_splits(splits: Mapping[str, Iterable[str]]) -> dict[str, str]:
    """episode id -> split name, from split name -> episode ids (dataset.json's `splits`)."""
    return {e: name for name, episodes in splits.items() for e in episodes}


def split_counts(n: int) -> tuple[int, int, int]:
    """(n_train, n_val, n_test) for n episodes."""
    if n < MIN_EPISODES:
        raise DatasetError(
            f"need at least {MIN_EPISODES} episodes with transitions (1 train, 1 val, 1 test), got {n}"
        )
    n_test = max(1, round(TEST_FRACTION * n))
    n_val = max(1, round(VAL_FRACTION * (n - n_test)))
    n_val = min(n_val, n - n_test - 1)  # keep at least one training episode
    return n - n_test - n_val, n_val, n_test


def _stratum_seed(seed: int, name: str) -> np.random.Generator:
    # A stable (process-independent) key per stratum; Python's hash() is salted.
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))


def _split_one(ids: list[str], seed: int, name: str) -> tuple[list[str], list[str], list[str]]:
    ids = sorted(ids)
    n_train, n_val, n_test = split_counts(len(ids))
    order = _stratum_seed(seed, name).permutation(len(ids))
    shuffled = [ids[i] for i in order]
    test = shuffled[:n_test]
    val = shuffled[n_test : n_test + n_val]
    return shuffled[n_test + n_val :], val, test


def extend_split(pinned: Mapping[str, str], episodes: Mapping[str, str], seed: int) -> Split:
    """A split of `episodes` (id -> task) that keeps every pinned episode's split and splits the new
    ones among themselves, as `split_episodes` does; fewer than MIN_EPISODES new episodes all train
    (a split of one or two would leave a split empty). Collection rounds add episodes this way, so an
    episode never moves between splits once it has one."""
    bad = {s for s in pinned.values() if s not in SPLITS}
    if bad:
        raise DatasetError(f"pinned splits must be {', '.join(SPLITS)}, got {sorted(bad)}")
    of = {e: pinned[e] for e in episodes if e in pinned}
    fresh = {e: t for e, t in episodes.items() if e not in pinned}
    if len(fresh) >= MIN_EPISODES:
        of.update(split_episodes(fresh, seed).of())
    else:
        of.update({e: "train" for e in fresh})
    return Split(*(tuple(sorted(e for e, s in of.items() if s == name)) for name in SPLITS))


def split_episodes(episodes: Mapping[str, str] | Iterable[str], seed: int) -> Split:
    """Split episode ids (or a mapping episode id -> task, to stratify by task) for a seed."""
    if isinstance(episodes, Mapping):
        tasks = {str(e): str(t) for e, t in episodes.items()}
    else:
        ids = list(episodes)
        if len(set(ids)) != len(ids):
            raise DatasetError("episode ids must be unique")
        tasks = {str(e): "" for e in ids}
    if not tasks:
        raise DatasetError(f"no episodes with transitions; need at least {MIN_EPISODES} episodes (1 train, 1 val, 1 test)")
    if len(tasks) < MIN_EPISODES:
        split_counts(len(tasks))  # raises with the count
    strata: dict[str, list[str]] = {}
    for e, t in tasks.items():
        strata.setdefault(t, []).append(e)
    big = {t: ids for t, ids in strata.items() if len(ids) >= MIN_EPISODES}
    small = [e for t, ids in strata.items() if len(ids) < MIN_EPISODES for e in ids]
    if small:
        # Tasks too small to split alone join the largest stratum (ties broken by name).
        host = max(big, key=lambda t: (len(big[t]), t)) if big else "mixed"
        big.setdefault(host, []).extend(small)
    train: list[str] = []
    val: list[str] = []
    test: list[str] = []
    for t in sorted(big):
        tr, va, te = _split_one(big[t], seed, t)
        train += tr
        val += va
        test += te
    return Split(tuple(sorted(train)), tuple(sorted(val)), tuple(sorted(test)))
