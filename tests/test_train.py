"""Train stage: early stopping, determinism, recovery of a known deviation, checkpoints, errors."""

from __future__ import annotations

import dataclasses
import json
import pickle
import shutil

import numpy as np
import pandas as pd
import pytest
import torch
from run_helpers import snapshot

from pipeline.augment.source import EpisodeTransitions
from pipeline.augment.config import AugmentConfig
from pipeline.augment.tables import build_tables, load_table, read_dataset
from pipeline.train.io import CheckpointError, load_mlp, load_weights, save_weights
from pipeline.train.loss import asymmetric_loss
from pipeline.train.model import make_mlp
from pipeline.runs.table_schema import table_columns
from pipeline.train.trainer import (
    TrainConfig, TrainError, deterministic_torch, early_stop_rows, fit, pair_seed, precondition_rates, summary_rows,
    train_all, train_pair,
)
from planner.constants import SCHEMA_VERSION
from planner.features import feature_names
from planner.digest import sha256_file
from planner.mde import MDE, MDELoadError
from planner.records import ModelPrediction, Transition
from planner.state import STATE_DIM

FAR = 0.05  # the known deviation: 0.10 m when the gripper is farther than this from the nearest rod


def known_deviation(state: np.ndarray) -> float:
    # Nearest rod, not rod0: the swap augmentation assumes deviations do not care which rod is rod0.
    d = min(np.linalg.norm(state[0:2] - state[4:6]), np.linalg.norm(state[0:2] - state[8:10]))
    return 0.10 if d > FAR else 0.002


def synthetic_episode(i: int, n: int = 8) -> EpisodeTransitions:
    """Pick transitions; the gripper is 0-3.5 cm or 6.5-25 cm from its nearest rod (a band around
    the 5 cm step is left out so the 1 cm augmentation noise cannot blur test labels)."""
    rng = np.random.default_rng([i, 99])
    ts = []
    for k in range(n):
        s = np.zeros(STATE_DIM)
        s[4:8] = [rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.1), 0.0115, rng.uniform(0, 3)]
        s[8:12] = s[4:8] + [rng.choice([-1, 1]) * rng.uniform(0.3, 0.4), rng.uniform(-0.1, 0.1), 0, 0]
        near = rng.random() < 0.5
        r = rng.uniform(0, 0.035) if near else rng.uniform(0.065, 0.25)
        ang = rng.uniform(0, 2 * np.pi)
        s[0:4] = [s[4] + r * np.cos(ang), s[5] + r * np.sin(ang), 0.2, 0]
        a = np.array([s[4], s[5], 0.0115, s[7] + np.pi / 2])
        predicted = s.copy()
        predicted[0] += known_deviation(s)  # the label is the `paper` deviation of this prediction
        preds = [ModelPrediction("analytical-pick-place", predicted, known_deviation(s), 0.0)]
        ts.append(Transition(k, "pick", a, s, s.copy(), True, 1.0, k, k + 1, preds))
    return EpisodeTransitions(f"ep{i:03d}", "rod-in-box", ts)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    ds = build_tables([synthetic_episode(i) for i in range(40)], root / "DATA", AugmentConfig(seed=0, n_noise=3))
    metrics = train_all(root / "DATA", root / "MDES", seed=5)
    return root, ds, metrics


# --- fitting --------------------------------------------------------------------------------


def test_early_stopping_when_val_loss_rises():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(24, 3))
    y = np.sin(3 * x[:, 0]) + x[:, 1] ** 2
    xv = rng.uniform(-1, 1, size=(40, 3))
    yv = -(np.sin(3 * xv[:, 0]) + xv[:, 1] ** 2)  # val follows the opposite function
    cfg = TrainConfig(max_epochs=300, patience=10, batch_size=8, seed=1)
    res = fit(x, y, xv, yv, cfg)
    assert res.stopped_early and res.epochs_run < cfg.max_epochs
    assert res.epochs_run == res.best_epoch + cfg.patience
    assert res.val_loss[-1] > min(res.val_loss) == res.val_loss[res.best_epoch - 1]
    assert res.train_loss[-1] < res.train_loss[0]  # it kept fitting train while val got worse
    # the kept "best" checkpoint is the one of the best epoch, not the last
    assert not all(torch.equal(res.best_state[k], res.last_state[k]) for k in res.best_state)
    net = make_mlp(3)
    net.load_state_dict(res.best_state)
    xs = torch.as_tensor(res.x_scaler.transform(xv), dtype=torch.float32)
    ys = torch.as_tensor(res.y_scaler.transform(yv.reshape(-1, 1)).reshape(-1), dtype=torch.float32)
    with torch.no_grad():
        assert asymmetric_loss(net(xs), ys).item() == pytest.approx(min(res.val_loss), rel=1e-5)


def test_same_seed_same_weights_other_seed_differs():
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(300, 4)), rng.normal(size=300)
    cfg = TrainConfig(max_epochs=15, patience=100, seed=3)
    a, b = fit(x, y, x[:20], y[:20], cfg), fit(x, y, x[:20], y[:20], cfg)
    c = fit(x, y, x[:20], y[:20], TrainConfig(max_epochs=15, patience=100, seed=4))
    assert all(torch.equal(a.best_state[k], b.best_state[k]) for k in a.best_state)
    assert all(torch.equal(a.last_state[k], b.last_state[k]) for k in a.last_state)
    assert not all(torch.equal(a.last_state[k], c.last_state[k]) for k in a.last_state)


def test_deterministic_context_restores_torch_settings():
    threads = torch.get_num_threads()
    before = torch.random.get_rng_state()
    with deterministic_torch(0):
        assert torch.get_num_threads() == 1 and torch.are_deterministic_algorithms_enabled()
        torch.rand(3)
    assert torch.get_num_threads() == threads
    assert not torch.are_deterministic_algorithms_enabled()
    assert torch.equal(torch.random.get_rng_state(), before)


def test_config_validation():
    with pytest.raises(ValueError):
        TrainConfig(patience=-1)
    with pytest.raises(ValueError):
        TrainConfig(max_epochs=0)
    assert TrainConfig(patience=0).patience == 0
    with pytest.raises(ValueError):
        TrainConfig(lr=-1.0)
    for bad in (dict(max_epochs=True), dict(max_epochs=3.0), dict(lr="0.1"), dict(per_task=1), dict(hidden=5000)):
        with pytest.raises(ValueError, match=next(iter(bad))):  # a bool is no count, a string no number
            TrainConfig(**bad)
    with pytest.raises(ValueError, match="patience"):  # a changed copy is checked as well
        dataclasses.replace(TrainConfig(), patience=-1)
    with pytest.raises(ValueError, match="hiden"):
        TrainConfig(hiden=3)


@pytest.mark.parametrize("early_stopping", ["episodes", "augmented"])
def test_scalers_use_the_train_split_only(early_stopping):
    cols = list(feature_names("pick"))
    rng = np.random.default_rng(2)
    rows = []
    for split, shift, n in (("train", 0.0, 60), ("val", 100.0, 10), ("test", -100.0, 10)):
        f = rng.normal(size=(n, len(cols))) + shift
        df = pd.DataFrame(f, columns=cols)
        df["deviation"], df["split"], df["task"], df["augmentation"] = 0.01 + shift, split, "rod-in-box", "none"
        df["wrong"] = False
        rows.append(df)
    df = pd.concat(rows, ignore_index=True)
    res = train_pair(df, "pick", "simulator", TrainConfig(max_epochs=2, early_stopping=early_stopping))
    train = df[df["split"] == "train"]
    if early_stopping == "augmented":  # 5 % of the train rows (3 of 60) stop training and are not fitted
        stop = early_stop_rows(len(train), 0)
        assert stop.sum() == 3 and res.metrics["n_stop"] == 3
        train = train[~stop]
    else:
        assert res.metrics["n_stop"] == 10
    assert np.allclose(res.fit.x_scaler.mean, train[cols].mean().to_numpy())
    assert np.allclose(res.fit.y_scaler.mean, [0.01])


def test_early_stop_rows_are_five_percent_seeded_and_never_all():
    a, b = early_stop_rows(1000, 7), early_stop_rows(1000, 7)
    assert a.sum() == 50 and np.array_equal(a, b) and not np.array_equal(a, early_stop_rows(1000, 8))
    assert early_stop_rows(2, 0).sum() == 1 and early_stop_rows(1, 0).sum() == 0
    assert early_stop_rows(3, 0).sum() == 1 and early_stop_rows(30, 0).sum() == 2  # 5 % rounded, at least one
    with pytest.raises(ValueError, match="early-stopping"):
        TrainConfig(early_stopping="test")


# --- train_all on synthetic transitions --------------------------------------------------


def test_recovers_a_known_deviation_function(trained):
    _, _, metrics = trained
    m = metrics["pairs"]["pick__analytical-pick-place"]
    assert m["n_test"] > 20
    assert m["test_mae_cm"] < 1.5, m  # stated bound: under 1.5 cm on held-out episodes
    # 0.1 m vs 0.002 m, dmax 3 cm: the precondition should separate them
    assert m["precision"] > 0.9 and m["recall"] > 0.9


def test_precondition_rates_by_hand():
    # dmax 0.03 on four rows, none on the fifth (a task without a threshold is not judged)
    pred = np.array([0.01, 0.03, 0.02, 0.05, 0.0])
    wrong = np.array([True, False, False, True, True])
    dmax = np.array([0.03, 0.03, 0.03, 0.03, np.nan])
    assert precondition_rates(pred, wrong, dmax) == {  # 0.03 itself is not below dmax: distrusted
        "n_judged": 4, "trusted": 2, "trusted_and_wrong": 1, "distrusted_and_right": 1,
        "trusted_and_wrong_rate": 0.5, "distrusted_and_right_rate": 0.5}
    right = precondition_rates(pred[:3], np.array([False, False, True]), dmax[:3])
    assert (right["trusted_and_wrong_rate"], right["distrusted_and_right_rate"]) == (0.5, 1.0)
    none = precondition_rates(np.array([0.5]), np.array([False]), np.array([0.03]))
    assert none["trusted_and_wrong_rate"] is None and none["distrusted_and_right_rate"] == 1.0
    everywhere = precondition_rates(np.array([0.0, 0.0, 0.0]), np.array([False, True, True]), np.full(3, 0.03))
    assert everywhere["trusted_and_wrong_rate"] == pytest.approx(2 / 3) and everywhere["distrusted_and_right_rate"] is None


def test_metrics_describe_the_observed_deviations_and_the_time_it_took(trained):
    root, ds, metrics = trained
    for name, m in metrics["pairs"].items():
        df = load_table(root / "DATA", name, ds)
        observed = df.loc[df["augmentation"] == "none", "deviation"]
        assert m["deviation_mean_cm"] == pytest.approx(observed.mean() * 100)
        assert m["deviation_std_cm"] == pytest.approx(observed.to_numpy().std() * 100)
        assert 0 < m["train_time_s"] < 300
    assert 0 < metrics["total_time_s"] < 600 and metrics["seed"] == 5
    assert metrics["hyperparameters"] == {k: v for k, v in dataclasses.asdict(TrainConfig()).items() if k != "seed"}


def test_outputs_meta_and_plots(trained):
    root, ds, metrics = trained
    pdir = root / "MDES" / "pick__analytical-pick-place"
    for f in ("weights.safetensors", "last.safetensors", "meta.json"):
        assert (pdir / f).is_file()
    assert (root / "MDES" / "plots" / "pick__analytical-pick-place.png").stat().st_size > 1000
    meta = json.loads((pdir / "meta.json").read_text())
    assert meta["schema_version"] == SCHEMA_VERSION
    assert meta["feature_names"] == list(feature_names("pick"))
    assert meta["tasks"] == ["rod-in-box"]
    # chosen on the validation rows, between the right rows' 0.002 m and the wrong rows' 0.10 m
    assert meta["dmax_source"]["rod-in-box"].startswith("data") and 0.002 < meta["dmax"]["rod-in-box"] < 0.10
    assert meta["dataset_hash"] == ds["content_hash"] == metrics["dataset_hash"]
    assert len(meta["scaler"]["features"]["mean"]) == 7 and len(meta["scaler"]["target"]["std"]) == 1
    assert meta["hyperparameters"]["lr"] == 5e-3 and meta["hyperparameters"]["patience"] == 20
    on_disk = json.loads((root / "MDES" / "metrics.json").read_text())
    assert on_disk["pairs"].keys() == metrics["pairs"].keys()
    for key in ("n_train", "n_val", "n_test", "epochs_run", "best_epoch", "test_mae_cm", "test_asym_loss",
                "frac_under_2cm", "precision", "recall"):
        assert key in on_disk["pairs"]["pick__analytical-pick-place"]
    rows = summary_rows(metrics)
    assert [r["pair"] for r in rows] == ["pick__analytical-pick-place"]
    assert rows[0]["n_train"] == metrics["pairs"]["pick__analytical-pick-place"]["n_train"]
    net, _ = load_mlp(pdir)
    assert isinstance(net, torch.nn.Module)


def test_retraining_gives_identical_weight_files(trained, tmp_path):
    root, _, _ = trained
    train_all(root / "DATA", tmp_path, pairs=["pick__analytical-pick-place"], seed=5)
    for f in ("weights.safetensors", "last.safetensors"):
        a = (root / "MDES" / "pick__analytical-pick-place" / f).read_bytes()
        assert (tmp_path / "pick__analytical-pick-place" / f).read_bytes() == a


def test_missing_pair_and_empty_table(trained, tmp_path):
    root, _, _ = trained
    with pytest.raises(TrainError, match="open-drawer__simulator"):
        train_all(root / "DATA", tmp_path, pairs=[("open-drawer", "simulator")])
    with pytest.raises(TrainError, match=r"'nonsense' is not a <skill>__<model> pair; .*DATA has pick__analytical-pick-place"):
        train_all(root / "DATA", tmp_path, pairs=["nonsense"])
    with pytest.raises(TrainError, match="empty"):
        train_pair(pd.DataFrame(columns=table_columns("pick")), "pick", "simulator", TrainConfig())
    with pytest.raises(TrainError, match="dataset.json"):
        train_all(tmp_path / "nowhere", tmp_path / "out")


# --- checkpoints ---------------------------------------------------------------------------------


class _Payload:
    """Unpickling this would create a marker file; a safe loader never gets that far."""

    marker = ""

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_pickled_checkpoint_is_refused(trained, tmp_path):
    root, _, _ = trained
    marker = tmp_path / "pwned"
    _Payload.marker = str(marker)
    evil = tmp_path / "weights.safetensors"
    torch.save({"0.weight": torch.zeros(2), "x": _Payload()}, evil)
    with pytest.raises(CheckpointError, match="not a safetensors file"):
        load_weights(evil)
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps(_Payload()))
    with pytest.raises(MDELoadError, match="refusing"):
        load_weights(plain)
    # the same refusal through a whole MDE dir (meta is valid, weights are a pickle)
    pdir = tmp_path / "pick__analytical-pick-place"
    pdir.mkdir()
    meta = json.loads((root / "MDES" / "pick__analytical-pick-place" / "meta.json").read_text())
    torch.save({"x": _Payload()}, pdir / "weights.safetensors")
    # its digest recorded, so the refusal is the parser's, not the integrity check's
    meta["weights"]["sha256"] = {"weights.safetensors": sha256_file(pdir / "weights.safetensors")}
    (pdir / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError):
        load_mlp(pdir)
    assert not marker.exists()


def test_save_load_roundtrip_and_shape_check(trained, tmp_path):
    net = make_mlp(7)
    sha = save_weights(tmp_path / "w.safetensors", net.state_dict())
    assert len(sha) == 64
    back = load_weights(tmp_path / "w.safetensors")
    assert all(torch.equal(back[k], v) for k, v in net.state_dict().items())
    assert set(back) == set(net.state_dict())
    # weights whose shapes do not fit the meta's architecture (7 inputs, MDE_HIDDEN wide) are refused,
    # by the training-side loader and by the planner's, even with a matching sha256
    root, _, _ = trained
    src = root / "MDES" / "pick__analytical-pick-place"
    extra = {**make_mlp(7).state_dict(), "head.bias": torch.zeros(1)}  # every tensor it needs, and one more
    for i, wrong in enumerate((make_mlp(7, hidden=8).state_dict(), make_mlp(6).state_dict(),
                               make_mlp(7, layers=3).state_dict(), extra)):
        pdir = tmp_path / f"case{i}" / "pick__analytical-pick-place"
        pdir.mkdir(parents=True)
        meta = json.loads((src / "meta.json").read_text())
        meta["weights"]["sha256"]["weights.safetensors"] = save_weights(pdir / "weights.safetensors", wrong)
        (pdir / "meta.json").write_text(json.dumps(meta))
        with pytest.raises(CheckpointError, match="does not fit the architecture"):
            load_mlp(pdir)
        with pytest.raises(MDELoadError, match="shape|do not match"):
            MDE.load(pdir)


def test_weights_file_holds_the_best_epoch_not_the_last(trained):
    root, ds, metrics = trained
    name = "pick__analytical-pick-place"
    m = metrics["pairs"][name]
    assert m["stopped_early"] and m["epochs_run"] == m["best_epoch"] + 20 > m["best_epoch"]
    pdir = root / "MDES" / name
    best, meta = load_mlp(pdir, "best")
    last, _ = load_mlp(pdir, "last")
    # the standardised early-stopping loss of each file (on 5 % of the augmented train rows, drawn from
    # the pair's seed), computed here from the table and the meta's scalers
    train = load_table(root / "DATA", name)
    train = train[train["split"] == "train"]
    val = train[early_stop_rows(len(train), m["seed"])]
    sc = meta["scaler"]
    x = (val[list(feature_names("pick"))].to_numpy() - np.array(sc["features"]["mean"])) / np.array(sc["features"]["std"])
    y = (val["deviation"].to_numpy() - sc["target"]["mean"][0]) / sc["target"]["std"][0]
    xt, yt = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    with torch.no_grad():
        best_loss = asymmetric_loss(best(xt).reshape(-1), yt).item()
        last_loss = asymmetric_loss(last(xt).reshape(-1), yt).item()
    assert best_loss == pytest.approx(m["best_val_loss"], rel=1e-4)
    assert last_loss > best_loss * (1 + 1e-4)


# --- several pairs: seeds and metrics.json ------------------------------------------------------------


def two_model_episode(i: int) -> EpisodeTransitions:
    """The synthetic pick episode, with a second model whose deviation is twice the first's."""
    ep = synthetic_episode(i, n=6)
    for t in ep.transitions:
        d = t.predictions[0].deviation
        t.predictions.append(ModelPrediction("simulator", t.state_before.copy(), 2 * d, 0.0))
    return ep


PAIRS = ("pick__analytical-pick-place", "pick__simulator")
QUICK = TrainConfig(max_epochs=4)


@pytest.fixture(scope="module")
def two_pairs(tmp_path_factory):
    root = tmp_path_factory.mktemp("two")
    build_tables([two_model_episode(i) for i in range(12)], root / "DATA", AugmentConfig(seed=0, n_noise=1))
    return root / "DATA"


def weight_bytes(out, name: str) -> tuple[bytes, bytes]:
    return tuple((out / name / f).read_bytes() for f in ("weights.safetensors", "last.safetensors"))


def test_each_pair_trains_under_its_own_seed(two_pairs, tmp_path):
    both = train_all(two_pairs, tmp_path / "both", seed=11, config=QUICK, plots=False)
    alone = train_all(two_pairs, tmp_path / "alone", pairs=[PAIRS[1]], seed=11, config=QUICK, plots=False)
    rev = train_all(two_pairs, tmp_path / "rev", pairs=list(PAIRS[::-1]), seed=11, config=QUICK, plots=False)
    assert list(both["pairs"]) == list(PAIRS) and list(alone["pairs"]) == [PAIRS[1]]
    # a pair's weights do not depend on which other pairs are trained, or in which order
    for out in ("alone", "rev"):
        assert weight_bytes(tmp_path / out, PAIRS[1]) == weight_bytes(tmp_path / "both", PAIRS[1])
    assert weight_bytes(tmp_path / "rev", PAIRS[0]) == weight_bytes(tmp_path / "both", PAIRS[0])
    seeds = [both["pairs"][p]["seed"] for p in PAIRS]
    assert seeds == [pair_seed(11, p) for p in PAIRS] and seeds[0] != seeds[1]
    assert alone["pairs"][PAIRS[1]]["seed"] == seeds[1] == rev["pairs"][PAIRS[1]]["seed"]
    assert len({pair_seed(s, p) for s in (0, 1, 11) for p in PAIRS}) == 6
    # another base seed, other weights
    other = train_all(two_pairs, tmp_path / "other", pairs=[PAIRS[1]], seed=12, config=QUICK, plots=False)
    assert other["pairs"][PAIRS[1]]["seed"] != seeds[1]
    assert weight_bytes(tmp_path / "other", PAIRS[1]) != weight_bytes(tmp_path / "both", PAIRS[1])


def test_metrics_of_earlier_pairs_are_merged(two_pairs, tmp_path):
    out = tmp_path / "MDES"
    first = train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=QUICK, plots=False)
    second = train_all(two_pairs, out, pairs=[PAIRS[1]], seed=1, config=QUICK, plots=False)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert list(second["pairs"]) == list(PAIRS) and on_disk["pairs"] == second["pairs"]
    assert second["pairs"][PAIRS[0]] == first["pairs"][PAIRS[0]]  # kept as it was
    # retraining a pair (its weights damaged) replaces its entry (one entry per pair)
    kept = weight_bytes(out, PAIRS[0])
    (out / PAIRS[0] / "weights.safetensors").write_bytes(b"damaged")
    third = train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=QUICK, plots=False)
    assert list(third["pairs"]) == list(PAIRS) and weight_bytes(out, PAIRS[0]) == kept
    assert third["pairs"][PAIRS[0]]["seed"] == pair_seed(1, PAIRS[0])
    assert third["pairs"][PAIRS[1]] == second["pairs"][PAIRS[1]]
    # an entry whose MDE dir is gone is dropped
    shutil.rmtree(out / PAIRS[1])
    fourth = train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=QUICK, plots=False)
    assert list(fourth["pairs"]) == [PAIRS[0]]
    # the entries come from each MDE's own meta.json: a damaged metrics.json loses none of them
    train_all(two_pairs, out, pairs=[PAIRS[1]], seed=1, config=QUICK, plots=False)
    (out / "metrics.json").write_text("{ not json")
    again = train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=QUICK, plots=False)
    assert list(again["pairs"]) == list(PAIRS)
    # an MDE of another schema version or without its metrics is not merged (one of another dataset
    # is refused: test_mdes_of_another_dataset_are_refused_before_anything_is_written)
    for key, value in (("schema_version", SCHEMA_VERSION + 1), ("metrics", None)):
        path = out / PAIRS[1] / "meta.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), key: value}))
        again = train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=QUICK, plots=False)
        assert list(again["pairs"]) == [PAIRS[0]], key
        train_all(two_pairs, out, pairs=[PAIRS[1]], seed=1, config=QUICK, plots=False)  # trained again


@pytest.fixture(scope="module")
def other_data(tmp_path_factory):
    """two_pairs' episodes augmented with another seed: another dataset of the same pairs."""
    root = tmp_path_factory.mktemp("other")
    build_tables([two_model_episode(i) for i in range(12)], root / "DATA", AugmentConfig(seed=1, n_noise=1))
    return root / "DATA"


@pytest.mark.parametrize("per_task", [False, True])
def test_mdes_of_another_dataset_are_refused_before_anything_is_written(two_pairs, other_data, tmp_path, per_task):
    assert read_dataset(other_data)["content_hash"] != read_dataset(two_pairs)["content_hash"]
    out = tmp_path / "MDES"
    config = dataclasses.replace(QUICK, per_task=per_task)
    train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=config, plots=False)
    before = snapshot(out)
    for pairs in ([PAIRS[1]], [PAIRS[0]], None):  # another pair, the same one, every pair
        with pytest.raises(TrainError, match="another dataset") as e:
            train_all(other_data, out, pairs=pairs, seed=1, config=config, plots=False)
        msg = str(e.value)
        assert str(out) in msg and str(other_data) in msg and "new --out" in msg and "\n" not in msg
        assert snapshot(out) == before  # nothing mixed, nothing replaced
    # the dataset they came from trains the other pair beside them, keeping the finished one
    both = train_all(two_pairs, out, seed=1, config=config, plots=False)
    after = snapshot(out)
    assert len(both["pairs"]) == 2 and all(after[p] == b for p, b in before.items() if p.endswith(".safetensors"))


def test_mdes_of_other_settings_are_refused_so_metrics_json_describes_every_pair(two_pairs, tmp_path):
    out = tmp_path / "MDES"
    train_all(two_pairs, out, pairs=[PAIRS[0]], seed=1, config=QUICK, plots=False)
    before = snapshot(out)
    for seed, config, said in ((1, dataclasses.replace(QUICK, max_epochs=2), "max_epochs 4, not 2"),
                               (2, QUICK, "base_seed 1, not 2"),
                               (1, dataclasses.replace(QUICK, dmax="paper"), "dmax tested, not paper")):
        for pairs in ([PAIRS[1]], None):  # another pair beside it, or every pair in its place
            with pytest.raises(TrainError, match="other settings") as e:
                train_all(two_pairs, out, pairs=pairs, seed=seed, config=config, plots=False)
            msg = str(e.value)
            assert str(out) in msg and f"{PAIRS[0]}: {said}" in msg and "new --out" in msg and "\n" not in msg
            assert snapshot(out) == before
    # the same settings train the other pair beside: metrics.json's settings are every pair's
    both = train_all(two_pairs, out, seed=1, config=QUICK, plots=False)
    assert list(both["pairs"]) == list(PAIRS)
    for p in PAIRS:
        hp = json.loads((out / p / "meta.json").read_text())["hyperparameters"]
        assert {k: hp[k] for k in both["hyperparameters"]} == both["hyperparameters"]
        assert (hp["base_seed"], hp["seed"]) == (both["seed"], both["pairs"][p]["seed"])


def test_the_command_refuses_another_datasets_mde_directory_in_one_line(two_pairs, other_data, tmp_path,
                                                                         monkeypatch, capsys):
    from cli_helpers import assert_one_line, run_cli

    out = tmp_path / "MDES"
    code, text = run_cli(monkeypatch, capsys, "train", str(two_pairs), "--out", str(out), "--pairs", PAIRS[0],
                         "--max-epochs", "2", "--quiet")
    assert code == 0, text
    before = snapshot(out)
    code, text = run_cli(monkeypatch, capsys, "train", str(other_data), "--out", str(out), "--pairs", PAIRS[1],
                         "--max-epochs", "2", "--quiet")
    assert_one_line(code, text, 2, str(out), "another dataset", "new --out")
    code, text = run_cli(monkeypatch, capsys, "train", str(two_pairs), "--out", str(out), "--pairs", PAIRS[1],
                         "--max-epochs", "3", "--quiet")
    assert_one_line(code, text, 2, str(out), "other settings", "max_epochs 2, not 3", "new --out")
    assert snapshot(out) == before


def test_no_validation_rows_trains_to_max_epochs_with_a_warning():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(40, 3)), rng.normal(size=40)
    res = fit(x, y, x[:0], y[:0], TrainConfig(max_epochs=7, seed=0))
    assert res.epochs_run == 7 == res.best_epoch and not res.stopped_early
    assert res.warnings and all(torch.equal(res.best_state[k], res.last_state[k]) for k in res.best_state)


def test_train_loss_is_the_epochs_mean_over_rows_and_an_unchanged_val_loss_is_no_improvement():
    # a learning rate too small to move any float32 weight: every epoch sees the same network, so its
    # train loss is the loss on all rows, its val loss never beats the first, and training stops after
    # `patience` epochs without improvement
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(50, 3)), rng.normal(size=50)
    res = fit(x, y, x[:9], y[:9], TrainConfig(max_epochs=40, patience=4, batch_size=16, lr=1e-30, seed=0))
    assert (res.best_epoch, res.epochs_run, res.stopped_early) == (1, 5, True)
    assert all(torch.equal(res.best_state[k], res.last_state[k]) for k in res.best_state)
    net = make_mlp(3)
    net.load_state_dict(res.last_state)
    xs = torch.as_tensor(res.x_scaler.transform(x), dtype=torch.float32)
    ys = torch.as_tensor(res.y_scaler.transform(y.reshape(-1, 1)).reshape(-1), dtype=torch.float32)
    with torch.no_grad():
        whole = asymmetric_loss(net(xs), ys).item()
    assert res.train_loss == pytest.approx([whole] * 5, rel=1e-5)
    assert len(set(res.val_loss)) == 1


def test_an_improvement_must_beat_the_best_by_min_delta():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(64, 3))
    y = np.sin(3 * x[:, 0]) + x[:, 1] ** 2
    free = fit(x, y, x[:16], y[:16], TrainConfig(max_epochs=30, patience=3, seed=1))
    assert free.best_epoch > 5  # it learns the function: the val loss keeps falling
    strict = fit(x, y, x[:16], y[:16], TrainConfig(max_epochs=30, patience=3, min_delta=10.0, seed=1))
    assert (strict.best_epoch, strict.epochs_run) == (1, 4)


def test_one_training_row_and_one_validation_row_are_enough_to_fit_and_stop():
    x, y = np.array([[0.1, 0.2, 0.3]]), np.array([0.05])
    res = fit(x, y, x + 0.01, y, TrainConfig(max_epochs=30, patience=3, seed=0))
    assert res.warnings == [] and len(res.val_loss) == res.epochs_run == len(res.train_loss)
    assert 1 <= res.best_epoch <= res.epochs_run and np.isfinite(res.val_loss).all()


def test_an_interrupted_training_resumes_where_it_stopped_with_the_same_bytes(two_pairs, tmp_path, monkeypatch):
    from pipeline.train import trainer

    fresh = train_all(two_pairs, tmp_path / "fresh", seed=3, config=QUICK, plots=False)
    out = tmp_path / "MDES"

    def stop_after_the_first(label, _metrics):
        raise KeyboardInterrupt  # as Ctrl-C between two MDEs

    with pytest.raises(KeyboardInterrupt):
        train_all(two_pairs, out, seed=3, config=QUICK, plots=False, progress=stop_after_the_first)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert list(on_disk["pairs"]) == [PAIRS[0]]  # it describes what was trained, nothing else
    trained = []
    real = trainer.train_pair
    monkeypatch.setattr(trainer, "train_pair", lambda df, skill, model, cfg: trained.append(skill + model) or
                        real(df, skill, model, cfg))
    again = train_all(two_pairs, out, seed=3, config=QUICK, plots=False)
    assert trained == ["picksimulator"]  # the finished MDE is kept, only the other one trains
    assert all(weight_bytes(out, n) == weight_bytes(tmp_path / "fresh", n) for n in PAIRS)
    assert {n: again["pairs"][n]["seed"] for n in PAIRS} == {n: fresh["pairs"][n]["seed"] for n in PAIRS}
    trained.clear()
    with pytest.raises(TrainError, match="other settings"):  # finished MDEs are never replaced by others
        train_all(two_pairs, out, seed=4, config=QUICK, plots=False)
    assert trained == []
    (out / PAIRS[0] / "weights.safetensors").write_bytes(b"damaged")
    train_all(two_pairs, out, seed=3, config=QUICK, plots=False)  # a damaged MDE is trained again
    assert trained == ["pickanalytical-pick-place"]


def test_the_eval_report_reads_each_mdes_own_meta(two_pairs, tmp_path):
    from pipeline.evaluate.runner import mde_settings
    from planner.mde import MDESet

    out = tmp_path / "MDES"
    metrics = train_all(two_pairs, out, seed=1, config=QUICK, plots=False)
    (out / "metrics.json").write_text("{ not json")  # a summary for people: eval never reads it
    task = metrics["pairs"][PAIRS[0]]["tasks"][0]
    settings = mde_settings(MDESet.load(out, task, complete=False))  # two pairs of the task's
    assert settings["deviation"] == json.loads((two_pairs / "dataset.json").read_text())["parameters"]["deviation"]
    assert (settings["dmax"], settings["dmax_precision"]) == (QUICK.dmax, QUICK.dmax_precision)
    assert settings["mde_metrics"] == {p: {k: v for k, v in metrics["pairs"][p].items() if k not in ("seed", "tasks")}
                                       for p in PAIRS}
