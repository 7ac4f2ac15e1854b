"""benchmarks/mde_transfer.py: each MDE set judged on the other collections' executed rows only."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # as when a script runs
import mde_transfer as mt  # noqa: E402

PAIR = ("lift-and-drop", "analytical-pick-place")
NAME = "lift-and-drop__analytical-pick-place"
TASK = "rod-in-drawer"


def _rows(xs, wrong, augmentation="none", task=TASK) -> pd.DataFrame:
    return pd.DataFrame({"x": xs, "deviation": [0.1 if w else 0.01 for w in wrong], "wrong": wrong,
                         "augmentation": augmentation, "task": task})


class _Threshold:
    """An MDE predicting its one feature: trusted where x < dmax."""
    feature_names = ("x",)

    def predict(self, feats):
        return np.asarray(feats, dtype=float)[:, 0]


@pytest.fixture
def two_collections(monkeypatch):
    tables = {
        "A": pd.concat([_rows([0.01, 0.02, 0.09], [False, False, True]),  # the row at 0.02 is shared with B
                        _rows([0.5], [False], augmentation="noise"), _rows([0.9], [False], task="rod-in-box")]),
        "B": pd.concat([_rows([0.02, 0.08, 0.03, 0.07], [False, False, True, True]),
                        _rows([0.6], [True], augmentation="swap")]),
    }
    monkeypatch.setattr(mt, "read_dataset", lambda data: {"pairs": {NAME: {}}, "name": str(data)})
    monkeypatch.setattr(mt, "load_table", lambda data, name, ds: tables[str(data)])
    dmax = {"a": 0.05, "b": 0.085}
    monkeypatch.setattr(mt, "MDESet", SimpleNamespace(load=lambda mdes, task: SimpleNamespace(
        mdes={PAIR: _Threshold()}, dmax={PAIR: dmax[str(mdes)]})))
    return [(Path("a"), Path("A")), (Path("b"), Path("B"))]


def test_each_set_is_judged_on_the_others_executed_rows_less_its_own(two_collections):
    rows = mt.transfer(two_collections, [NAME], [TASK])
    a, b = rows
    # A's set (dmax 0.05) on B's rows less the shared 0.02, without B's augmented copy: right 0.08
    # distrusted, wrong 0.03 trusted, wrong 0.07 not
    assert (a["mdes"], a["right_distrusted"], a["right"], a["wrong_trusted"], a["wrong"]) == ("a", 1, 1, 1, 2)
    # B's set (dmax 0.085) on A's RodInDrawer rows less the shared one: right 0.01 trusted, wrong 0.09 not
    assert (b["mdes"], b["right_distrusted"], b["right"], b["wrong_trusted"], b["wrong"]) == ("b", 0, 1, 0, 1)
    assert a["dmax"] == 0.05 and b["pair"] == NAME and b["task"] == TASK


def test_only_the_pairs_asked_for_are_judged(two_collections):
    assert mt.transfer(two_collections, ["pick__simulator"], [TASK]) == []


@pytest.mark.parametrize("text", ["", "pick", "pick__nosuch", "lift-and-drop__simulator,x"])
def test_a_pair_list_names_known_pairs(text):
    import argparse
    with pytest.raises(argparse.ArgumentTypeError):
        mt._pair_list(text)


@pytest.mark.parametrize("given, words", [
    (["--collection", "m", "d"], "two or more --collection"),
    (["--collection", "m", "nodata", "--collection", "m2", "d2"], "dataset.json not found"),
    (["--collection", "m", "d", "--collection", "m2", "d2", "--pairs", "pick__nosuch"], "unknown pair"),
])
def test_what_cannot_be_judged_is_refused_in_one_line(tmp_path, monkeypatch, capsys, given, words):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["mde_transfer.py", *given])
    with pytest.raises(SystemExit) as exc:
        mt.main()
    err = capsys.readouterr().err
    assert exc.value.code == 2 and words in err and "Traceback" not in err
