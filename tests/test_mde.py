"""Planner-side MDE inference: numpy equals torch, loading checks, precondition, speed."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.augment.source import EpisodeTransitions
from pipeline.augment.tables import build_tables
from pipeline.train.io import load_mlp
from pipeline.train.trainer import TrainConfig, train_all
from planner.constants import DMAX
from planner.features import features
from planner.mde import MDE, MDELoadError, MDESet
from planner.records import ModelPrediction, Transition
from planner.state import STATE_DIM

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("simulator", "analytical-pick-place")


def episode(i: int) -> EpisodeTransitions:
    rng = np.random.default_rng([i, 7])
    ts = []
    for k in range(6):
        skill = ("pick", "lift-and-drop")[k % 2]
        s = np.zeros(STATE_DIM)
        s[0:12] = rng.uniform(-0.3, 0.6, size=12)
        a = rng.uniform(-0.3, 0.6, size=4)
        d = 0.02 + 0.1 * float(np.linalg.norm(s[0:2] - s[4:6]))
        preds = [ModelPrediction(m, s.copy(), d * (1 + j), 0.0) for j, m in enumerate(MODELS)]
        ts.append(Transition(k, skill, a, s, s.copy(), True, 1.0, k, k + 1, preds))
    return EpisodeTransitions(f"ep{i:02d}", "rod-in-box", ts)


@pytest.fixture(scope="module")
def mdes_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("mde")
    build_tables([episode(i) for i in range(12)], root / "DATA", seed=0, n_noise=2)
    train_all(root / "DATA", root / "MDES", seed=0, config=TrainConfig(max_epochs=30), plots=False)
    return root / "MDES"


def copy_dir(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("plots", "metrics.json"))
    return dst


def rand_batch(n: int = 64, n_params: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.3, 0.6, size=(n, STATE_DIM)), rng.uniform(-0.3, 0.6, size=(n, n_params))


def test_numpy_inference_equals_torch_forward(mdes_dir):
    pdir = mdes_dir / "pick__simulator"
    mde = MDE.load(pdir)
    net, meta = load_mlp(pdir)
    net = net.double()
    states, params = rand_batch(200)
    f = features(states, params)
    sc = meta["scaler"]
    x = (f - np.array(sc["features"]["mean"])) / np.array(sc["features"]["std"])
    with torch.no_grad():
        z = net(torch.as_tensor(x, dtype=torch.float64)).reshape(-1).numpy()
    expected = z * sc["target"]["std"][0] + sc["target"]["mean"][0]
    got = mde.predict(f)
    assert got.shape == (200,) and got.dtype == np.float64
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert all(w.dtype == np.float64 and b.dtype == np.float64 for w, b in mde.layers)


def test_predict_checks_feature_width(mdes_dir):
    mde = MDE.load(mdes_dir / "pick__simulator")
    with pytest.raises(ValueError, match="expects features"):
        mde.predict(np.zeros((3, 5)))
    assert mde.predict(np.zeros(7)).shape == (1,)


def test_precondition_matches_prediction_and_defaults_to_true(mdes_dir):
    ms = MDESet.load(mdes_dir, "rod-in-box")
    assert set(ms.mdes) == {(s, m) for s in ("pick", "lift-and-drop") for m in MODELS}
    states, params = rand_batch(64)
    pred = ms.get("pick", "simulator").predict(features(states, params))
    ok = ms.precondition("pick", "simulator", states, params)
    assert ok.dtype == bool and ok.shape == (64,)
    assert np.array_equal(ok, pred < DMAX["rod-in-box"]["pick"])
    # no MDE for this pair: the precondition holds everywhere (as in the original)
    assert ms.precondition("pick", "analytical-drawer", states, params).all()
    assert ms.predict("pick", "analytical-drawer", states, params) is None
    # dmax overrides, per skill or per pair
    loose = MDESet.load(mdes_dir, "rod-in-box", dmax={"pick": 10.0, "lift-and-drop__simulator": -1.0})
    assert loose.precondition("pick", "simulator", states, params).all()
    assert not loose.precondition("lift-and-drop", "simulator", states, params).any()


def test_precondition_batch_of_64_is_fast(mdes_dir):
    ms = MDESet.load(mdes_dir, "rod-in-box")
    states, params = rand_batch(64)
    for _ in range(50):
        ms.precondition("pick", "simulator", states, params)
    times = []
    for _ in range(1000):
        t0 = time.perf_counter()
        ms.precondition("pick", "simulator", states, params)
        times.append(time.perf_counter() - t0)
    assert np.median(times) <= 0.2e-3, f"median {np.median(times) * 1e3:.3f} ms"


def test_refuses_missing_dir_and_empty_dir(tmp_path):
    with pytest.raises(MDELoadError, match="not found"):
        MDESet.load(tmp_path / "nope", "rod-in-box")
    with pytest.raises(MDELoadError, match="no MDEs"):
        MDESet.load(tmp_path, "rod-in-box")


def test_refuses_another_schema_version(mdes_dir, tmp_path):
    d = copy_dir(mdes_dir, tmp_path / "MDES")
    meta_path = d / "pick__simulator" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["schema_version"] = 999
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(MDELoadError, match="schema_version 999") as e:
        MDESet.load(d, "rod-in-box")
    assert "pick__simulator" in str(e.value) and "\n" not in str(e.value)


def test_refuses_another_task(mdes_dir):
    with pytest.raises(MDELoadError, match="rod-in-box data only, not rod-in-drawer"):
        MDESet.load(mdes_dir, "rod-in-drawer")
    with pytest.raises(MDELoadError, match="unknown task"):
        MDESet.load(mdes_dir, "rod-in-space")


def test_refuses_changed_feature_names(mdes_dir, tmp_path):
    d = copy_dir(mdes_dir, tmp_path / "MDES")
    meta_path = d / "lift-and-drop__simulator" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["feature_names"] = meta["feature_names"][::-1]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(MDELoadError, match="feature names"):
        MDESet.load(d, "rod-in-box")


def test_refuses_pickled_or_tampered_weights(mdes_dir, tmp_path):
    d = copy_dir(mdes_dir, tmp_path / "MDES")
    w = d / "pick__simulator" / "weights.safetensors"
    w.write_bytes(w.read_bytes()[:-4] + b"\0\0\0\0")
    with pytest.raises(MDELoadError, match="sha256"):
        MDE.load(d / "pick__simulator")
    torch.save({"0.weight": torch.zeros(1), "obj": object()}, w)
    with pytest.raises(MDELoadError, match="not a safetensors file"):
        MDE.load(d / "pick__simulator")


def test_inference_does_not_import_torch(mdes_dir):
    code = (
        "import sys, numpy as np\n"
        "from planner.mde import MDESet\n"
        f"ms = MDESet.load({str(mdes_dir)!r}, 'rod-in-box')\n"
        "ok = ms.precondition('pick', 'simulator', np.zeros((4, 16)), np.zeros((4, 4)))\n"
        "assert ok.shape == (4,)\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)
