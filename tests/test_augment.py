"""Augment stage: leak-free episode splits, rod swap, seeded noise, tables and dataset.json."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.augment.augment import STATE_NOISE_COLUMNS, noisy_copies, param_sigmas, swap_rod_slots
from pipeline.augment.config import NOISE_YAW_SIGMA, AugmentConfig
from pipeline.augment.source import DatasetError, EpisodeTransitions, PairRows
from pipeline.augment.splits import split_counts, split_episodes
from pipeline.augment.tables import build_tables, load_table
from pipeline.runs.table_schema import table_columns
from planner.constants import NOISE_PARAM_SIGMA, SKILL_PARAMS, TEST_FRACTION
from planner.features import DISTANCE_FEATURES, feature_names, features
from planner.records import ModelPrediction, Transition
from planner.state import ROD0, ROD1, STATE_DIM


def make_episode(i: int, task: str = "rod-in-box", n: int = 4, models=("simulator", "analytical-pick-place")) -> EpisodeTransitions:
    rng = np.random.default_rng(i)
    ts = []
    for k in range(n):
        skill = ("pick", "lift-and-drop")[k % 2]
        s = np.zeros(STATE_DIM)
        s[0:4] = [rng.uniform(0.3, 0.5), rng.uniform(-0.2, 0.2), 0.2, 0.0]
        s[4:8] = [rng.uniform(0.3, 0.6), rng.uniform(0.0, 0.2), 0.0115, rng.uniform(0, 3)]
        s[8:12] = [rng.uniform(0.3, 0.6), rng.uniform(-0.3, -0.1), 0.0115, rng.uniform(0, 3)]
        a = np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.2, 0.2), 0.05, rng.uniform(-1, 1)])
        preds = [ModelPrediction(m, s.copy(), float(rng.uniform(0, 0.1)), 0.0) for m in models]
        ts.append(Transition(k, skill, a, s, s.copy(), True, 1.0, k, k + 1, preds))
    return EpisodeTransitions(f"ep{i:03d}", task, ts)


def make_episodes(n_box: int = 12, n_drawer: int = 0) -> list[EpisodeTransitions]:
    return [make_episode(i) for i in range(n_box)] + [make_episode(100 + i, "rod-in-drawer") for i in range(n_drawer)]


# --- splits ------------------------------------------------------------------------------

episode_sets = st.sets(st.text("abcdefghij0123456789-_", min_size=1, max_size=8), min_size=3, max_size=80)


@settings(max_examples=60, deadline=None)
@given(ids=episode_sets, seed=st.integers(0, 2**32 - 1), rnd=st.randoms(use_true_random=False))
def test_split_disjoint_complete_and_order_independent(ids, seed, rnd):
    ids = list(ids)
    split = split_episodes(ids, seed)
    parts = [set(split.train), set(split.val), set(split.test)]
    assert parts[0].isdisjoint(parts[1]) and parts[0].isdisjoint(parts[2]) and parts[1].isdisjoint(parts[2])
    assert parts[0] | parts[1] | parts[2] == set(ids)
    assert len(split.test) >= 1 and len(split.val) >= 1 and len(split.train) >= 1
    assert (len(split.train), len(split.val), len(split.test)) == split_counts(len(ids))
    shuffled = ids[:]
    rnd.shuffle(shuffled)
    assert split_episodes(shuffled, seed) == split  # stable for a seed, whatever the order


@settings(max_examples=40, deadline=None)
@given(
    n_box=st.integers(0, 30), n_drawer=st.integers(0, 30), seed=st.integers(0, 1000),
    rnd=st.randoms(use_true_random=False),
)
def test_stratified_split_disjoint_and_stable(n_box, n_drawer, seed, rnd):
    tasks = {f"b{i}": "rod-in-box" for i in range(n_box)} | {f"d{i}": "rod-in-drawer" for i in range(n_drawer)}
    if len(tasks) < 3:
        with pytest.raises(DatasetError):
            split_episodes(tasks, seed)
        return
    split = split_episodes(tasks, seed)
    assert sorted(split.train + split.val + split.test) == sorted(tasks)
    assert len(set(split.train + split.val + split.test)) == len(tasks)
    items = list(tasks.items())
    rnd.shuffle(items)
    assert split_episodes(dict(items), seed) == split
    for task, n in (("rod-in-box", n_box), ("rod-in-drawer", n_drawer)):
        if n >= 3 and n_box != 1 and n_box != 2 and n_drawer not in (1, 2):
            # each task split on its own (no small task merged in): it has val and test episodes
            assert any(tasks[e] == task for e in split.val) and any(tasks[e] == task for e in split.test)


def test_split_counts_and_seed_dependence():
    assert split_counts(43) == (31, 6, 6)  # test round(0.15 * 43), val round(0.15 * 37)
    assert split_counts(3) == (1, 1, 1)
    assert split_counts(20)[2] == round(TEST_FRACTION * 20)
    ids = [f"e{i}" for i in range(40)]
    assert split_episodes(ids, 1) == split_episodes(ids, 1)
    assert split_episodes(ids, 1) != split_episodes(ids, 2)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_too_few_episodes(n):
    with pytest.raises(DatasetError, match="at least 3 episodes"):
        split_episodes([f"e{i}" for i in range(n)], 0)


def test_build_tables_needs_episodes(tmp_path):
    with pytest.raises(DatasetError, match="at least 3"):
        build_tables([], tmp_path, AugmentConfig(seed=0, n_noise=1))
    with pytest.raises(DatasetError, match="at least 3"):
        build_tables(make_episodes(2), tmp_path, AugmentConfig(seed=0, n_noise=1))


# --- swap ---------------------------------------------------------------------------------


def test_swap_is_an_involution_and_moves_the_right_columns():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(50, STATE_DIM))
    a = rng.normal(size=(50, 4))
    before = s.copy()
    w = swap_rod_slots(s)
    assert np.array_equal(s, before)  # a copy: the observed rows are not touched
    assert np.array_equal(swap_rod_slots(w), s)
    assert np.array_equal(w[:, ROD0], s[:, ROD1]) and np.array_equal(w[:, ROD1], s[:, ROD0])
    others = np.r_[0:4, 12:STATE_DIM]
    assert np.array_equal(w[:, others], s[:, others])
    f, g = features(s, a), features(w, a)
    names = list(feature_names("pick"))
    i0, i1, i01 = (names.index(n) for n in DISTANCE_FEATURES)
    assert np.allclose(g[:, i0], f[:, i1]) and np.allclose(g[:, i1], f[:, i0])
    assert np.allclose(g[:, i01], f[:, i01])
    assert np.array_equal(g[:, 3:], f[:, 3:])


def test_features_are_the_planar_distances_then_the_parameters_by_hand():
    s = np.zeros(STATE_DIM)
    s[0:4] = [0.4, 0.0, 0.25, 1.0]  # the hand, 25 cm up: heights and yaws are not features
    s[4:8] = [0.5, 0.12, 0.0115, 0.3]
    s[8:12] = [0.3, 0.15, 0.05, -2.0]
    a = np.array([0.45, -0.1, 0.18, 0.7])
    f = features(s, a)
    assert f.shape == (1, 7)
    assert np.allclose(f[0], [math.hypot(0.1, 0.12), math.hypot(0.1, 0.15), math.hypot(0.2, 0.03),
                              0.45, -0.1, 0.18, 0.7], rtol=0, atol=1e-12)
    assert list(feature_names("pick")) == [*DISTANCE_FEATURES, *(f"param_{p}" for p in SKILL_PARAMS["pick"])]


# --- tables -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("data")
    eps = make_episodes(12, 8)
    ds = build_tables(eps, out, AugmentConfig(seed=3, n_noise=5))
    return out, eps, ds


def test_tables_columns_and_files(built):
    out, _, ds = built
    assert (out / "dataset.json").is_file()
    assert json.loads((out / "dataset.json").read_text()) == ds
    assert not list(out.rglob("*.tmp"))  # atomic writes leave no temp files
    for name, entry in ds["pairs"].items():
        df = pd.read_parquet(out / entry["file"])
        assert tuple(df.columns) == table_columns(entry["skill"])
        assert df["transition"].dtype == np.int64
        assert set(df["augmentation"]) <= {"none", "swap", "noise"}
        assert entry["rows"] == {s: int((df["split"] == s).sum()) for s in ("train", "val", "test")}
        train = df[df["split"] == "train"]
        n_obs = int((train["augmentation"] == "none").sum())
        assert entry["train_by_augmentation"] == {"none": n_obs, "swap": n_obs, "noise": 2 * n_obs * 5}
        observed = df[df["augmentation"] == "none"]
        assert entry["transitions"] == {s: int((observed["split"] == s).sum()) for s in ("train", "val", "test")}
        assert entry["transitions"]["train"] == n_obs
        assert entry["episodes"] == {s: observed.loc[observed["split"] == s, "source_episode"].nunique()
                                     for s in ("train", "val", "test")}
        assert load_table(out, name, ds).equals(df)


def test_provenance_and_no_leak(built):
    out, eps, ds = built
    split = ds["splits"]
    split_of = {e: s for s, lst in split.items() for e in lst}
    for entry in ds["pairs"].values():
        df = pd.read_parquet(out / entry["file"])
        # every row's split is the split of its source episode: no augmented copy of val/test in train
        assert (df["split"] == df["source_episode"].map(split_of)).all()
        assert set(df.loc[df["split"] == "train", "source_episode"]).isdisjoint(split["val"] + split["test"])
        assert (df.loc[df["split"] != "train", "augmentation"] == "none").all()
        train = df[df["split"] == "train"]
        n_obs = int((train["augmentation"] == "none").sum())
        assert (train["augmentation"] == "swap").sum() == n_obs
        assert (train["augmentation"] == "noise").sum() == 2 * n_obs * 5
        # each augmented row keeps the (episode, transition) and label of an observed row
        obs = train[train["augmentation"] == "none"].set_index(["source_episode", "transition"])
        aug = train[train["augmentation"] != "none"]
        keys = list(zip(aug["source_episode"], aug["transition"]))
        assert np.array_equal(obs.loc[keys, "deviation"].to_numpy(), aug["deviation"].to_numpy())
        assert (obs.loc[keys, "task"].to_numpy() == aug["task"].to_numpy()).all()
        # the swap exchanged the ee-rod distances, kept rod-rod and the parameters
        swap = train[train["augmentation"] == "swap"]
        o = obs.loc[list(zip(swap["source_episode"], swap["transition"]))]
        assert np.allclose(swap["dist_ee_rod0"], o["dist_ee_rod1"]) and np.allclose(swap["dist_ee_rod1"], o["dist_ee_rod0"])
        assert np.allclose(swap["dist_rod0_rod1"], o["dist_rod0_rod1"])
        assert np.allclose(swap["param_x"], o["param_x"])


def test_dataset_json_counts_and_parameters(built):
    _, eps, ds = built
    assert ds["parameters"]["seed"] == 3 and ds["parameters"]["n_noise"] == 5
    assert ds["parameters"]["state_sigma"] == 0.01 and ds["parameters"]["param_sigma"] == NOISE_PARAM_SIGMA
    assert sorted(sum(ds["splits"].values(), [])) == sorted(e.episode for e in eps)
    assert len(ds["content_hash"]) == 64
    assert set(ds["pairs"]) == {f"{s}__{m}" for s in ("pick", "lift-and-drop") for m in ("simulator", "analytical-pick-place")}


def test_noise_is_seeded_deterministic_and_sized(tmp_path):
    eps = make_episodes(15)
    a = build_tables(eps, tmp_path / "a", AugmentConfig(seed=7, n_noise=40))
    b = build_tables(list(reversed(eps)), tmp_path / "b", AugmentConfig(seed=7, n_noise=40))  # input order does not matter
    c = build_tables(eps, tmp_path / "c", AugmentConfig(seed=8, n_noise=40))
    assert a["content_hash"] == b["content_hash"] != c["content_hash"]
    df = pd.read_parquet(tmp_path / "a" / a["pairs"]["pick__simulator"]["file"])
    assert df.equals(pd.read_parquet(tmp_path / "b" / b["pairs"]["pick__simulator"]["file"]))
    train = df[df["split"] == "train"]
    base = train[train["augmentation"] != "noise"]
    noise = train[train["augmentation"] == "noise"]
    n_base = len(base)
    # noisy copies are copy-major repeats of (original + swap)
    for col, sigma in (("param_x", NOISE_PARAM_SIGMA), ("param_z", NOISE_PARAM_SIGMA), ("param_yaw", NOISE_YAW_SIGMA)):
        diff = noise[col].to_numpy() - np.tile(base[col].to_numpy(), len(noise) // n_base)
        assert abs(diff.std() - sigma) < 0.15 * sigma, col
    # the rod-rod distance moves only through the 1 cm state noise (two rods: ~1.4 cm per axis)
    d = noise["dist_rod0_rod1"].to_numpy() - np.tile(base["dist_rod0_rod1"].to_numpy(), len(noise) // n_base)
    assert 0.008 < d.std() < 0.02



def _rows(n: int) -> PairRows:
    rng = np.random.default_rng(n)
    return PairRows(rng.uniform(0.0, 0.5, (n, STATE_DIM)), rng.uniform(0.0, 0.5, (n, 4)), np.zeros(n),
                    np.zeros(n, dtype=bool), np.full(n, "ep", dtype=object), np.arange(n),
                    np.full(n, "rod-in-box", dtype=object), np.full(n, "none", dtype=object))


@pytest.mark.parametrize("rows, copies", [(1, 1), (1, 3), (5, 1), (5, 0), (0, 2)])
def test_noisy_copies_are_as_many_as_asked(rows, copies):
    cfg = AugmentConfig()
    out = noisy_copies(_rows(rows), "pick", copies, np.random.default_rng(0), cfg)
    assert len(out) == rows * copies and out.states.shape == (rows * copies, STATE_DIM)
    assert set(out.augmentation) <= {"noise"}


def test_noise_is_centred_with_the_configured_spread():
    cfg = AugmentConfig()
    base = _rows(50)
    out = noisy_copies(base, "pick", 200, np.random.default_rng(1), cfg)
    cols = list(STATE_NOISE_COLUMNS)
    ds = out.states[:, cols] - np.tile(base.states[:, cols], (200, 1))
    da = out.params - np.tile(base.params, (200, 1))
    n = len(out)
    assert np.all(np.abs(ds.mean(axis=0)) < 4 * cfg.state_sigma / np.sqrt(n))
    assert np.allclose(ds.std(axis=0), cfg.state_sigma, rtol=0.05)
    sig = param_sigmas("pick", cfg)
    assert np.all(np.abs(da.mean(axis=0)) < 4 * sig / np.sqrt(n))
    assert np.allclose(da.std(axis=0), sig, rtol=0.05)
    untouched = [i for i in range(STATE_DIM) if i not in cols]  # width, yaws, drawer: as observed
    assert np.array_equal(out.states[:, untouched], np.tile(base.states[:, untouched], (200, 1)))

def test_config_validation():
    with pytest.raises(ValueError):
        AugmentConfig(n_noise=-1)
    with pytest.raises(ValueError):
        AugmentConfig(state_sigma=math.nan)


@pytest.mark.parametrize("what", ["deviation", "state", "params"])
def test_nan_values_name_the_episode(tmp_path, what):
    eps = make_episodes(5)
    t = eps[2].transitions[1]
    if what == "deviation":
        t.predictions[0].deviation = float("nan")
    elif what == "state":
        t.state_before[5] = np.nan
    else:
        t.params[0] = np.nan
    with pytest.raises(DatasetError, match=eps[2].episode):
        build_tables(eps, tmp_path, AugmentConfig(seed=0, n_noise=1))


def test_duplicate_episode_ids_are_refused(tmp_path):
    eps = make_episodes(4)
    eps[1].episode = eps[0].episode
    with pytest.raises(DatasetError, match="twice"):
        build_tables(eps, tmp_path, AugmentConfig(seed=0, n_noise=1))


def test_an_empty_episode_id_is_refused(tmp_path):
    eps = make_episodes(4)
    eps[2].episode = ""
    with pytest.raises(DatasetError, match="episode id must be a non-empty string, got ''"):
        build_tables(eps, tmp_path, AugmentConfig(seed=0, n_noise=1))


def test_a_row_beyond_the_table_bound_is_refused_naming_its_first_episode():
    from pipeline.augment.tables import rows_to_frame
    from pipeline.runs.table_schema import MAX_ABS_VALUE

    n = 4
    s = np.zeros((n, STATE_DIM))
    rows = PairRows(s, np.zeros((n, 4)), np.full(n, MAX_ABS_VALUE), np.zeros(n, bool),
                    np.array(["epA", "epB", "epC", "epD"], dtype=object), np.arange(n, dtype=np.int64),
                    np.full(n, "rod-in-box", dtype=object), np.full(n, "none", dtype=object))
    split = np.full(n, "train", dtype=object)
    assert len(rows_to_frame(rows, "pick", split)) == n  # the bound itself fits
    rows.params[0, 0] = -MAX_ABS_VALUE  # a parameter at the bound: fits too
    assert len(rows_to_frame(rows, "pick", split)) == n
    for field, i, value in (("deviation", 1, MAX_ABS_VALUE * 1.001), ("deviation", 1, np.nan),
                            ("params", 1, -MAX_ABS_VALUE * 1.001), ("params", 1, np.inf)):
        bad = PairRows(**{**vars(rows), field: getattr(rows, field).copy()})
        getattr(bad, field)[i if field == "deviation" else (i, 1)] = value
        getattr(bad, field)[2 if field == "deviation" else (2, 1)] = value
        with pytest.raises(DatasetError, match="^episode epB: non-finite features or deviations, or beyond 1000"):
            rows_to_frame(bad, "pick", split)


def test_empty_episodes_do_not_take_a_split_slot(tmp_path):
    eps = make_episodes(4) + [EpisodeTransitions("no-plan", "rod-in-box", [])]
    ds = build_tables(eps, tmp_path, AugmentConfig(seed=0, n_noise=0))
    assert ds["empty_episodes"] == ["no-plan"]
    assert "no-plan" not in sum(ds["splits"].values(), [])


def test_param_sigmas_cover_every_skill():
    cfg = AugmentConfig()
    for skill, names in SKILL_PARAMS.items():
        sig = param_sigmas(skill, cfg)
        assert len(sig) == len(names)
        assert all(s == (cfg.yaw_sigma if n == "yaw" else cfg.param_sigma) for s, n in zip(sig, names))


def test_random_module_unused():
    # the split must not depend on Python's global RNG
    random.seed(1)
    a = split_episodes([f"e{i}" for i in range(10)], 0)
    random.seed(2)
    assert split_episodes([f"e{i}" for i in range(10)], 0) == a


def test_rebuild_removes_tables_of_pairs_no_longer_present(tmp_path):
    build_tables(make_episodes(5), tmp_path, AugmentConfig(seed=0, n_noise=0))
    assert (tmp_path / "tables" / "pick__analytical-pick-place.parquet").exists()
    eps = [make_episode(i, models=("simulator",)) for i in range(5)]
    ds = build_tables(eps, tmp_path, AugmentConfig(seed=0, n_noise=0))
    assert sorted(p.stem for p in (tmp_path / "tables").glob("*.parquet")) == sorted(ds["pairs"])


def _files(folder: Path) -> dict[str, bytes]:
    return {str(f.relative_to(folder)): f.read_bytes() for f in sorted(folder.rglob("*")) if f.is_file()}


@pytest.mark.parametrize("episodes, config, words", [
    (make_episodes(6), AugmentConfig(seed=1, n_noise=2), "built with seed=0, not 1; "),
    (make_episodes(6), AugmentConfig(seed=0, n_noise=3), "built with n_noise=2, not 3; "),
    (make_episodes(6), AugmentConfig(seed=0, n_noise=2, deviation="paper"), "built with deviation='contact', not 'paper'; "),
    (make_episodes(4), AugmentConfig(seed=0, n_noise=2), "of other episodes (6 there, 4 here: 2 of its episodes not "
                                                         "among these); "),
    (make_episodes(8), AugmentConfig(seed=0, n_noise=2), "of other episodes (6 there, 8 here: 2 new); "),
    (make_episodes(4) + make_episodes(7)[5:], AugmentConfig(seed=0, n_noise=2),
     "of other episodes (6 there, 6 here: 1 of its episodes not among these, 1 new); "),
])
def test_a_dataset_directory_holds_one_dataset(tmp_path, episodes, config, words):
    """A build from other episodes or with other settings is refused before anything is written (MDEs may
    have been trained on the tables there); the same build again rewrites them identically."""
    first = build_tables(make_episodes(6), tmp_path, AugmentConfig(seed=0, n_noise=2))
    before = _files(tmp_path)
    with pytest.raises(DatasetError) as e:
        build_tables(episodes, tmp_path, config)
    assert str(e.value) == (f"{tmp_path} holds a dataset {words}choose another --out, or delete "
                            f"{tmp_path / 'dataset.json'} to build afresh")
    assert _files(tmp_path) == before
    assert build_tables(make_episodes(6), tmp_path, AugmentConfig(seed=0, n_noise=2)) == first
    assert _files(tmp_path) == before
    (tmp_path / "dataset.json").unlink()  # as the message says: then the other build is made
    assert build_tables(episodes, tmp_path, config)["parameters"]["n_noise"] == config.n_noise


def test_a_dataset_json_that_does_not_read_is_replaced_by_the_build(tmp_path):
    build_tables(make_episodes(6), tmp_path, AugmentConfig(seed=0, n_noise=2))
    (tmp_path / "dataset.json").write_text("{ cut")
    ds = build_tables(make_episodes(4), tmp_path, AugmentConfig(seed=1, n_noise=1))
    assert json.loads((tmp_path / "dataset.json").read_text()) == ds and len(ds["episode_tasks"]) == 4


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["splits"]["test"].append(d["splits"]["train"][0]), "both the train and the test split"),
    (lambda d: d["parameters"].update(deviation="bogus"), "deviation"),
    (lambda d: d["parameters"].update(n_noise="lots"), "n_noise"),
])
def test_dataset_json_edited_with_its_hash_recomputed_is_still_refused(built, tmp_path, edit, words):
    import shutil

    from pipeline.augment.tables import dataset_hash, read_dataset

    out, _, _ = built
    copy = tmp_path / "data"
    shutil.copytree(out, copy)
    d = json.loads((copy / "dataset.json").read_text())
    edit(d)
    d["content_hash"] = dataset_hash(d)
    (copy / "dataset.json").write_text(json.dumps(d))
    with pytest.raises(DatasetError, match=words):
        read_dataset(copy)


def test_a_pair_whose_recorded_tasks_differ_from_its_rows_is_refused(built, tmp_path):
    # per-task training picks a task's rows by the tasks dataset.json lists for the pair
    import shutil

    from pipeline.augment.tables import dataset_hash

    out, _, _ = built
    copy = tmp_path / "data"
    shutil.copytree(out, copy)
    d = json.loads((copy / "dataset.json").read_text())
    d["pairs"]["pick__simulator"]["tasks"] = ["rod-in-drawer"]
    d["content_hash"] = dataset_hash(d)
    (copy / "dataset.json").write_text(json.dumps(d))
    with pytest.raises(DatasetError, match="holds rows of"):
        load_table(copy, "pick__simulator")


def test_a_dataset_reformatted_with_its_keys_reordered_still_reads_and_a_symlinked_table_does_not(built, tmp_path):
    import shutil

    from pipeline.augment.tables import read_dataset

    out, _, ds = built
    copy = Path(shutil.copytree(out, tmp_path / "data"))
    reordered = dict(reversed(list(ds.items())))
    (copy / "dataset.json").write_text(json.dumps(reordered, indent=4))  # e.g. a tool that pretty-prints
    assert read_dataset(copy) == ds
    name = sorted(ds["pairs"])[0]
    table = copy / ds["pairs"][name]["file"]
    aside = tmp_path / "aside.parquet"
    table.rename(aside)
    table.symlink_to(aside)  # the same bytes, through a link
    with pytest.raises(DatasetError, match="missing or not a regular file"):
        load_table(copy, name)


def test_each_row_carries_its_predictions_deviation_and_the_judges_verdict():
    from pipeline.augment.source import collect_rows
    from planner.deviation import contact_deviation, wrong

    eps = make_episodes(3)
    shift = {}  # (episode, transition, model) -> how far the prediction puts rod1 off, along x
    for ep in eps:
        for t in ep.transitions:
            for j, p in enumerate(t.predictions):
                shift[(ep.episode, t.index, p.model)] = d = 0.02 * (j + 1) * (t.index + 1)
                p.predicted = p.predicted.copy()
                p.predicted[ROD1.start] += d
    by_key = {(ep.episode, t.index): t for ep in eps for t in ep.transitions}
    for measure in ("paper", "contact"):
        rows, tasks = collect_rows(reversed(eps), measure)  # in any order: rows sorted by episode
        assert tasks == {ep.episode: "rod-in-box" for ep in eps}
        assert sorted(rows) == [("lift-and-drop", m) for m in ("analytical-pick-place", "simulator")] + [
            ("pick", m) for m in ("analytical-pick-place", "simulator")]
        verdicts = []
        for (skill, model), r in rows.items():
            assert list(r.episode) == sorted(r.episode) and set(r.task) == {"rod-in-box"}
            assert set(r.augmentation) == {"none"}
            for i, (episode, index) in enumerate(zip(r.episode, r.transition)):
                t = by_key[(episode, index)]
                pred = next(p.predicted for p in t.predictions if p.model == model)
                assert t.skill == skill
                want = 0.5 * shift[(episode, index, model)] if measure == "paper" else contact_deviation(
                    pred, t.state_after, "rod-in-box")
                assert r.deviation[i] == pytest.approx(want, abs=1e-12)
                assert r.wrong[i] == wrong(pred, t.state_after, "rod-in-box", skill)
                np.testing.assert_array_equal(r.states[i], t.state_before)
                np.testing.assert_array_equal(r.params[i], t.params)
                verdicts.append(bool(r.wrong[i]))
        assert True in verdicts and False in verdicts  # the judge's verdict is read, not a constant
