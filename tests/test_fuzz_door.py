"""Fuzzing the door: damaged manifest lines, run.json, trials lines, meta.json, dataset.json and recipes,
read in-process by the pipeline's own readers. The promise: a clean acceptance, or a UserError of one
line (the CLI's exit 2); never another exception. Small and seeded so CI runs it in well under a minute."""

from __future__ import annotations

import copy
import dataclasses
import json
import shutil
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mde_helpers import write_hand_mde
from test_door import make_run

from pipeline.augment.config import AugmentConfig
from pipeline.augment.runs import load_runs
from pipeline.augment.tables import DATASET_FILE, build_tables, read_dataset
from pipeline.recipe import DATASETS_DIR, parse_recipe
from pipeline.runs.manifest import MANIFEST
from pipeline.runs.run_dir import RUN_INFO, read_run_info
from pipeline.runs.trials import TRIALS, read_trials
from planner.errors import UserError
from planner.mde import MDE

TASK = "rod-in-box"
FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
OUTCOMES: dict[str, Counter] = {}

scalars = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats()
           | st.text(max_size=12) | st.sampled_from(["../x.mcap", "/etc/passwd", "episodes/episode_000001.mcap",
                                                      "rod-in-box", "ours", "pick", "simulator", "NaN", "0" * 64]))
values = st.recursive(scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c,
                                                                                      max_size=3), max_leaves=6)


@st.composite
def damaged(draw, base, leaf=values):
    """`base` with 1-3 edits, each somewhere in its nesting: a value replaced, a key dropped or added."""
    obj = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        node = obj
        while True:
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            if not keys:
                break
            k = draw(st.sampled_from(keys))
            if isinstance(node[k], (dict, list)) and node[k] and draw(st.booleans()):
                node = node[k]
                continue
            how = draw(st.sampled_from(["replace", "drop", "add"] if isinstance(node, dict) else ["replace"]))
            if how == "replace":
                node[k] = draw(leaf)
            elif how == "drop":
                del node[k]
            else:
                node[draw(st.text(min_size=1, max_size=6))] = draw(leaf)
            break
    return obj


def text_of(obj) -> st.SearchStrategy[str]:
    """The JSON text of obj, or a damaged form of it: cut anywhere, or replaced by other bytes."""
    text = json.dumps(obj)
    return st.one_of(st.just(text), st.integers(0, len(text)).map(lambda n: text[:n]),
                     st.text(max_size=30), st.just("[" * 5000))


def plain(obj):
    """What a reader returned, as plain JSON-able data, to compare with the undamaged file's."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, float) and obj != obj:
        return "NaN"
    return obj if isinstance(obj, (str, int, float, bool, type(None))) else repr(obj)


BASELINES: dict[str, object] = {}


def changed(a, b, at: str = "") -> list[str]:
    """Where two plain values differ, as paths (`pairs.x.file`, `[2].seed`)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [p for k in sorted(set(a) | set(b), key=str)
                for p in (changed(a[k], b[k], f"{at}.{k}") if k in a and k in b
                          else [f"+{at}.{k}"] if k in b else [f"{at}.{k}"])]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [p for i, (x, y) in enumerate(zip(a, b)) for p in changed(x, y, f"{at}[{i}]")]
    return [] if a == b else [at or "(whole)"]


def check(kind: str, read, damage, case: str) -> None:
    """The promise: after `damage()`, `read()` returns, or raises a UserError of one line. An accepted
    file is counted as unchanged (the reader returns what it returns for the undamaged file: the edit was
    to something the reader ignores, such as an added key) or as read with other values (listed)."""
    if kind not in BASELINES:
        BASELINES[kind] = plain(read())
    damage()
    try:
        got = plain(read())
    except UserError as e:
        assert "\n" not in str(e), str(e)
        OUTCOMES.setdefault(kind, Counter())["refused"] += 1
    else:
        diff = changed(BASELINES[kind], got)
        if not diff:
            outcome = "accepted, unchanged"
        elif all(d.startswith("+") for d in diff):  # schemas allow unknown keys; no reader looks at them
            outcome = "accepted, unknown keys added"
        else:
            outcome = "accepted, other values"
            ACCEPTED.setdefault(kind, []).append(f"{', '.join(diff[:4])}  <- {case}")
        OUTCOMES.setdefault(kind, Counter())[outcome] += 1


ACCEPTED: dict[str, list[str]] = {}


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    for kind, c in sorted(OUTCOMES.items()):
        print(f"\nfuzz {kind}: {sum(c.values())} cases, {c['refused']} refused with one line, "
              f"{c['accepted, unchanged']} accepted unchanged, {c['accepted, unknown keys added']} accepted with "
              f"unknown keys added, {c['accepted, other values']} accepted with other (valid) values")
        for case in ACCEPTED.get(kind, [])[:40]:
            print(f"    other values: {case[:200]}")


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("fuzz")
    run = make_run(root / "run", 4)
    build_tables(load_runs([run]), root / "data", AugmentConfig(n_noise=1))
    mde = write_hand_mde(root / "MDES", "pick", "simulator", [TASK])
    return {"root": root, "run": run, "data": root / "data", "mde": mde,
            "lines": [json.loads(x) for x in (run / MANIFEST).read_text().splitlines()],
            "run_info": json.loads((run / RUN_INFO).read_text()),
            "dataset": json.loads((root / "data" / DATASET_FILE).read_text()),
            "meta": json.loads((mde / "meta.json").read_text())}


def fresh(base: dict, key: str) -> Path:
    """A copy of the base run/data/MDE dir to damage, one per example."""
    dst = base["root"] / f"work-{key}"
    shutil.rmtree(dst, ignore_errors=True)
    return Path(shutil.copytree(base[key], dst))


@FUZZ
@given(data=st.data())
def test_damaged_manifest_lines(base, data):
    run = fresh(base, "run")
    lines = [json.dumps(x) for x in base["lines"]]
    i = data.draw(st.integers(0, len(lines) - 1))
    lines[i] = data.draw(damaged(base["lines"][i]).map(json.dumps) | text_of(base["lines"][i]))
    check("manifest line", lambda: load_runs([run]),
          lambda: (run / MANIFEST).write_text("\n".join(lines) + "\n"), f"line {i}: {lines[i]}")


@FUZZ
@given(data=st.data())
def test_damaged_run_json(base, data):
    run = fresh(base, "run")
    text = data.draw(damaged(base["run_info"]).map(json.dumps) | text_of(base["run_info"]))
    check("run.json", lambda: (read_run_info(run, "fix it"), load_runs([run])),
          lambda: (run / RUN_INFO).write_text(text), text)


TRIAL = {"task": TASK, "method": "ours", "seed": 3, "trial": 0, "plan_found": True, "goal_reached": False,
         "planning_time_s": 1.5, "model_evals": {"pick": {"simulator": 3}},
         "plan": [{"skill": "pick", "model": "simulator", "params": [0.1, 0.2, 0.0, 0.3]}], "executed": []}
TRIAL2 = TRIAL | {"trial": 1, "seed": 4}


@FUZZ
@given(line=damaged(TRIAL2).map(json.dumps) | text_of(TRIAL2))
def test_damaged_trial_lines(base, line):
    out = base["root"] / "eval"
    out.mkdir(exist_ok=True)
    (out / TRIALS).write_text(json.dumps(TRIAL) + "\n" + json.dumps(TRIAL2) + "\n")
    check("trials line", lambda: read_trials(out),
          lambda: (out / TRIALS).write_text(json.dumps(TRIAL) + "\n" + line + "\n"), line)


@FUZZ
@given(data=st.data())
def test_damaged_meta_json(base, data):
    d = base["mde"]
    text = data.draw(damaged(base["meta"]).map(json.dumps) | text_of(base["meta"]))
    (d / "meta.json").write_text(json.dumps(base["meta"]))
    check("meta.json", lambda: MDE.load(d), lambda: (d / "meta.json").write_text(text), text)


@FUZZ
@given(data=st.data())
def test_damaged_dataset_json(base, data):
    d = base["data"]
    text = data.draw(damaged(base["dataset"]).map(json.dumps) | text_of(base["dataset"]))
    (d / DATASET_FILE).write_text(json.dumps(base["dataset"]))
    check("dataset.json", lambda: read_dataset(d), lambda: (d / DATASET_FILE).write_text(text), text)


RECIPE = tomllib.loads((DATASETS_DIR / "small.toml").read_text())
toml_values = st.recursive(st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=12),
                           lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c, max_size=3),
                           max_leaves=6)


@FUZZ
@given(raw=damaged(RECIPE, leaf=toml_values))
def test_damaged_recipes(raw):
    BASELINES.setdefault("recipe", plain(parse_recipe(RECIPE, "fuzz.toml")))
    check("recipe", lambda: parse_recipe(raw, "fuzz.toml"), lambda: None, json.dumps(raw))


def leaf_paths(obj, at=()):
    """Every path to a leaf (or an empty table) of a nested dict/list."""
    if isinstance(obj, dict) and obj:
        return [p for k, v in obj.items() for p in leaf_paths(v, (*at, k))]
    if isinstance(obj, list) and obj:
        return [p for i, v in enumerate(obj) for p in leaf_paths(v, (*at, i))]
    return [at]


def with_value(obj, path, value):
    obj = copy.deepcopy(obj)
    node = obj
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return obj


WRONG_TYPES = [5, -1, 0, 1.5, float("nan"), float("inf"), True, "x", [], {}, [1, 2], {"a": 1}]


def recipe_keys() -> list[tuple]:
    """Every key a recipe may hold (present in the small recipe or not), and every section."""
    from pipeline.recipe import CollectConfig, EvalConfig, RoundsConfig
    from pipeline.train.config import TrainConfig
    from planner.domain import PlannerSettings

    names = lambda cls, *skip: [f.name for f in dataclasses.fields(cls) if f.name not in skip]  # noqa: E731
    keys = [("name",), ("seed",)] + [(k,) for k in ("collect", "augment", "train", "eval", "rounds")]
    keys += [("collect", k) for k in names(CollectConfig)] + [("eval", k) for k in names(EvalConfig)]
    keys += [(sec, "planner", k) for sec in ("collect", "eval") for k in names(PlannerSettings)]
    keys += [("augment", k) for k in names(AugmentConfig, "seed")] + [("train", k) for k in names(TrainConfig, "seed")]
    keys += [("rounds", k) for k in names(RoundsConfig)]
    return sorted(set(keys + [p for p in leaf_paths(RECIPE) if len(p) <= 3]), key=str)


def _at(obj, path):
    for k in path:
        obj = obj.get(k) if isinstance(obj, dict) else None
    return obj


def same_kind(value, original) -> bool:
    """A value a reader may take in place of `original`: a number for a number (an int for a float
    is how TOML users write 5.0), a string for a string, a table for a table; never a bool for a number."""
    num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)  # noqa: E731
    if original is None:  # a key the recipe leaves at its default: compare with the dataclass default
        return True
    if num(original):
        return num(value)
    return type(value) is type(original)


RECIPE_SWEEP = [(path, v) for path in recipe_keys() for v in WRONG_TYPES]


@pytest.mark.parametrize("path, value", RECIPE_SWEEP, ids=lambda x: None)
def test_every_recipe_value_of_a_wrong_type_is_refused_or_read(path, value):
    # a sweep, not a sample: every key and section a recipe may hold, with every kind of value
    raw = with_value(RECIPE, path, value) if len(path) == 1 or isinstance(_at(RECIPE, path[:-1]), dict) else None
    if raw is None:  # the section the key belongs in is absent from the small recipe: add it
        raw = copy.deepcopy(RECIPE)
        node = raw
        for k in path[:-1]:
            node = node.setdefault(k, {})
        node[path[-1]] = value
    BASELINES.setdefault("recipe sweep", plain(parse_recipe(RECIPE, "fuzz.toml")))
    case = f"{'.'.join(map(str, path))} = {value!r}"
    before = OUTCOMES.get("recipe sweep", Counter())["accepted, other values"]
    check("recipe sweep", lambda: parse_recipe(raw, "fuzz.toml"), lambda: None, case)
    if OUTCOMES["recipe sweep"]["accepted, other values"] > before:  # read, with another value
        default = plain(parse_recipe({}, "fuzz.toml"))
        original = _at(RECIPE, path) if _at(RECIPE, path) is not None else _at(default, path)
        assert same_kind(value, original), f"{case} was accepted in place of {original!r}"
