"""Which recorded setting differs first from the asked-for ones (pipeline/runs/settings.py)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.runs.settings import first_difference, flat

names = st.text(alphabet="abcdxyz", min_size=1, max_size=3)
leaves = st.one_of(st.integers(-3, 3), st.booleans(), st.none(), st.text("ab", max_size=2))
nested = st.recursive(leaves, lambda inner: st.dictionaries(names, inner, max_size=3), max_leaves=8)


def test_flat_names_nested_settings_by_their_dotted_path():
    assert flat({"collect": {"episodes": 4, "seed": 1}, "dmax": "tested"}) == {
        "collect.episodes": 4, "collect.seed": 1, "dmax": "tested"}
    assert flat({"a": {"b": {"c": [1, 2]}}}) == {"a.b.c": [1, 2]}  # a list is a value, not a level
    assert flat({}) == {} and flat({"a": {}}) == {}  # an empty section has no setting


@given(st.dictionaries(names, nested, max_size=4))
@settings(max_examples=200, deadline=None)
def test_flat_keeps_every_leaf_and_nothing_else(tree):
    def leaves_of(node, at=""):
        for k, v in node.items():
            yield from leaves_of(v, f"{at}{k}.") if isinstance(v, dict) else [(f"{at}{k}", v)]
    assert sorted(flat(tree).items(), key=str) == sorted(leaves_of(tree), key=str)
    assert not any(isinstance(v, dict) for v in flat(tree).values())


def test_the_first_difference_is_the_first_differing_name_in_sorted_order():
    have = {"b": 1, "c": 2, "d": 3}
    assert first_difference(have, dict(have)) is None
    assert first_difference(have, {"b": 1, "c": 9, "d": 9}) == "c"  # not "d", though both differ
    assert first_difference(have, {"b": 1, "c": 2}) == "d"  # recorded only
    assert first_difference(have, {"a": 0, **have}) == "a"  # asked for only, and first by name
    # a setting a file written before it lacks matches its default None, not another value
    assert first_difference({"a": 1}, {"a": 1, "x": None}) is None
    assert first_difference({"a": 1}, {"a": 1, "x": 0}) == "x"
    assert first_difference({"a": 1, "x": False}, {"a": 1}) == "x"
    assert first_difference({}, {}) is None


@given(st.dictionaries(names, leaves, max_size=5), st.dictionaries(names, leaves, max_size=5))
@settings(max_examples=300, deadline=None)
def test_the_first_difference_is_symmetric_and_none_only_when_equal(have, want):
    k = first_difference(have, want)
    assert k == first_difference(want, have)
    assert (k is None) == ({a: v for a, v in have.items() if v is not None}
                           == {a: v for a, v in want.items() if v is not None})  # a missing setting is None
    if k is not None:
        assert have.get(k) != want.get(k)
        assert all(have.get(j) == want.get(j) for j in set(have) | set(want) if j < k)
