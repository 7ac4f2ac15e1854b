"""Episode splits by hand: counts from the fractions (15 % test, then 5 % of the rest val), strata
per task and where small tasks go."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline.augment.splits import DatasetError, Split, split_counts, split_episodes


@pytest.mark.parametrize(("n", "counts"), [
    (3, (1, 1, 1)),  # test max(1, round(0.45)) = 1, val max(1, round(0.1)) = 1
    (4, (2, 1, 1)),  # test round(0.6) = 1, val max(1, round(0.15)) = 1
    (5, (3, 1, 1)),
    (10, (7, 1, 2)),  # test round(1.5) = 2, val max(1, round(0.15 * 8 = 1.2)) = 1
    (43, (31, 6, 6)),  # test round(6.45) = 6, val round(0.15 * 37 = 5.55) = 6
    (100, (72, 13, 15)),  # test 15, val round(0.15 * 85 = 12.75) = 13
])
def test_split_counts_by_hand(n, counts):
    assert split_counts(n) == counts


def ids(prefix: str, n: int) -> dict[str, str]:
    return {f"{prefix}{i:02d}": prefix for i in range(n)}


def restricted(split: Split, keep: set[str]) -> dict[str, list[str]]:
    return {name: [e for e in getattr(split, name) if e in keep] for name in ("train", "val", "test")}


def test_each_large_task_is_split_on_its_own():
    # a 3-episode task is large enough (1 train, 1 val, 1 test) and does not change the other's split
    a, b = ids("a", 3), ids("b", 10)
    both = split_episodes(a | b, seed=5)
    assert restricted(both, set(a)) == split_episodes(a, seed=5).as_dict()
    assert restricted(both, set(b)) == split_episodes(b, seed=5).as_dict()
    assert [len(v) for v in restricted(both, set(a)).values()] == [1, 1, 1]
    assert [len(v) for v in restricted(both, set(b)).values()] == [7, 1, 2]


def test_small_tasks_join_the_largest_stratum():
    a, b, c = ids("a", 5), ids("b", 10), ids("c", 2)
    got = split_episodes(a | b | c, seed=3)
    # c (2 episodes) is split as part of b's stratum, under b's name
    as_b = split_episodes(a | b | {e: "b" for e in c}, seed=3)
    assert got == as_b
    # ties in size go to the later name
    a5, b5, c1 = ids("a", 5), ids("b", 5), ids("c", 1)
    assert split_episodes(a5 | b5 | c1, 0) == split_episodes(a5 | b5 | {e: "b" for e in c1}, 0)
    # all tasks small: one stratum, "mixed"
    small = ids("a", 2) | ids("b", 2)
    assert split_episodes(small, 1) == split_episodes({e: "mixed" for e in small}, 1)
    assert [len(getattr(split_episodes(small, 1), s)) for s in ("train", "val", "test")] == [2, 1, 1]


def test_split_object_and_refusals():
    s = split_episodes([f"e{i}" for i in range(10)], 0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.train = ()  # type: ignore[misc]
    assert s.of() == {e: name for name in ("train", "val", "test") for e in getattr(s, name)}
    assert all(list(getattr(s, n)) == sorted(getattr(s, n)) for n in ("train", "val", "test"))
    with pytest.raises(DatasetError, match="unique"):
        split_episodes(["a", "b", "c", "a"], 0)
    with pytest.raises(DatasetError, match="no episodes"):
        split_episodes({}, 0)
    with pytest.raises(DatasetError, match="at least 3"):
        split_episodes({"a": "x", "b": "y"}, 0)


def test_the_last_train_episode_is_kept_when_val_would_take_it(monkeypatch):
    import pipeline.augment.splits as splits

    # with a val fraction of 0.9, 4 episodes: 1 test, val would take round(0.9 * 3) = 3, capped at 2
    monkeypatch.setattr(splits, "VAL_FRACTION", 0.9)
    assert splits.split_counts(4) == (1, 2, 1)
    assert splits.split_counts(10) == (1, 7, 2)  # test round(1.5) = 2, val round(7.2) = 7 <= 10 - 2 - 1


def test_extend_split_by_hand():
    from pipeline.augment.splits import extend_split, split_episodes
    from pipeline.augment.source import DatasetError

    box = lambda names: {e: "rod-in-box" for e in names}  # noqa: E731
    pinned = {"a": "train", "b": "val", "c": "test", "gone": "train"}
    split = extend_split(pinned, box("abcdef"), seed=1)
    of = split.of()
    assert (of["a"], of["b"], of["c"]) == ("train", "val", "test") and "gone" not in of
    # three new episodes are split among themselves as split_episodes splits them: one each
    assert {e: of[e] for e in "def"} == split_episodes(box("def"), 1).of()
    assert sorted(of[e] for e in "def") == ["test", "train", "val"]
    assert split.train == tuple(sorted(e for e in of if of[e] == "train"))
    few = extend_split(pinned, box("abcxy"), seed=1).of()  # two new: too few to split, both train
    assert few["x"] == few["y"] == "train"
    with pytest.raises(DatasetError, match="pinned splits"):
        extend_split({"a": "holdout"}, box("a"), seed=0)
