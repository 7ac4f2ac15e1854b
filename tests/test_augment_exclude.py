"""`pipe augment --exclude EPISODE --splits-from DATA`: tables that differ from another dataset's by the
excluded episodes alone, every other episode in the split that dataset gave it."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from cli_helpers import run_cli
from test_door import make_run, one_line_exit_2


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("runs") / "run", n=8)


def _splits(data):
    return json.loads((data / "dataset.json").read_text())["splits"]


def test_an_excluded_episode_leaves_the_others_in_their_splits(eight, tmp_path, monkeypatch, capsys):
    assert run_cli(monkeypatch, capsys, "augment", str(eight), "--out", str(tmp_path / "all"), "--quiet")[0] == 0
    every = _splits(tmp_path / "all")
    gone = every["test"][0]  # an episode of the smallest split, so the rest could not be drawn alike by chance
    code, text = run_cli(monkeypatch, capsys, "augment", str(eight), "--out", str(tmp_path / "less"), "--quiet",
                         "--exclude", gone, "--splits-from", str(tmp_path / "all"))
    assert code == 0 and f"left out: {gone}" in text
    assert _splits(tmp_path / "less") == {s: [e for e in eps if e != gone] for s, eps in every.items()}
    table = pd.read_parquet(tmp_path / "less" / "tables" / "pick__simulator.parquet")
    assert gone not in set(table["source_episode"]) and len(set(table["source_episode"])) == 7


@pytest.mark.parametrize("given, words", [
    (["--exclude", "run/episode_000099"], ("--exclude", "run/episode_000099", "is no episode", "run/episode_000000")),
    (["--splits-from", "nowhere"], ("nowhere", "dataset.json not found", "pipe augment")),
])
def test_an_exclusion_or_split_source_that_is_not_there_is_refused(eight, tmp_path, monkeypatch, capsys, given,
                                                                     words):
    monkeypatch.chdir(tmp_path)
    code, text = run_cli(monkeypatch, capsys, "augment", str(eight), "--out", str(tmp_path / "d"), "--quiet", *given)
    one_line_exit_2(code, text, *words)
    assert not (tmp_path / "d").exists()
