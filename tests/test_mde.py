"""Planner-side MDE inference: numpy equals torch, loading checks, precondition (its speed is measured by
benchmarks/models.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mde_helpers import FLOOR, write_hand_mde

from pipeline.augment.source import EpisodeTransitions
from pipeline.augment.config import AugmentConfig
from pipeline.augment.tables import build_tables
from pipeline.train.io import load_mlp
from pipeline.train.trainer import TrainConfig, train_all
from planner.digest import sha256_file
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
    build_tables([episode(i) for i in range(12)], root / "DATA", AugmentConfig(seed=0, n_noise=2))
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


def hand_states() -> tuple[np.ndarray, np.ndarray]:
    """Five states with rod0 at (0.5, 0); their MDE values by hand (see mde_helpers):
    A d0 0.125, d2 0.25 -> 0.01;  B d0 0.25, d2 0.25 -> 0.01 + 0.025 = 0.035;
    C d0 0.0625, d2 0.375 -> 0.01 + 0.00625 + 0.025 = 0.04125;  D d0 0.0625, d2 0.3125 -> 0.02875;
    E d0 0.1875, d2 0.25 -> 0.0225;  F d0 0.5, d2 0.25 -> 0.085.
    The heights and yaws differ from row to row: the features are xy distances only."""
    rows = [((0.375, 0.0), (0.5, 0.25)), ((0.25, 0.0), (0.5, 0.25)), ((0.5, 0.0625), (0.5, 0.375)),
            ((0.4375, 0.0), (0.5, 0.3125)), ((0.3125, 0.0), (0.5, 0.25)), ((0.0, 0.0), (0.5, 0.25))]
    states = np.zeros((len(rows), STATE_DIM))
    for i, (ee, rod1) in enumerate(rows):
        states[i, 0:4] = [*ee, 0.1 + 0.05 * i, 0.3 * i]
        states[i, 4:8] = [0.5, 0.0, 0.0115, -0.2 * i]
        states[i, 8:12] = [*rod1, 0.0115 + 0.01 * i, 1.0]
    params = np.tile([0.5, 0.0, 0.0115, 0.7], (len(rows), 1))
    return states, params


HAND_VALUES = [0.01, 0.035, 0.04125, 0.02875, 0.0225, 0.085]


def test_precondition_is_mde_below_dmax_with_hand_worked_values(tmp_path):
    for skill in ("pick", "lift-and-drop"):
        write_hand_mde(tmp_path, skill, "simulator", ["rod-in-box"])
    states, params = hand_states()
    ms = MDESet.load(tmp_path, "rod-in-box", complete=False)
    np.testing.assert_allclose(ms.predict("pick", "simulator", states, params), HAND_VALUES, rtol=0, atol=1e-12)
    # rod-in-box dmax: pick 3 cm, lift-and-drop 8 cm
    assert ms.precondition("pick", "simulator", states, params).tolist() == [True, False, False, True, True, False]
    assert ms.precondition("lift-and-drop", "simulator", states, params).tolist() == [True] * 5 + [False]
    # rod-in-drawer dmax: pick 3 cm, lift-and-drop 5 cm
    drawer = tmp_path / "drawer"
    for skill in ("pick", "lift-and-drop"):
        write_hand_mde(drawer, skill, "simulator", ["rod-in-drawer"])
    md = MDESet.load(drawer, "rod-in-drawer", complete=False)
    assert md.precondition("lift-and-drop", "simulator", states, params).tolist() == [True, True, True, True, True,
                                                                                      False]
    assert md.dmax == {("pick", "simulator"): 0.03, ("lift-and-drop", "simulator"): 0.05}
    # a partial set (complete=False, as the viewers load it): a pair without an MDE holds everywhere
    # and has no estimate; planners load complete sets (tests/test_door.py)
    ok = ms.precondition("pick", "analytical-pick-place", states, params)
    assert ok.dtype == bool and ok.tolist() == [True] * 6
    assert ms.predict("pick", "analytical-pick-place", states, params) is None
    # overrides: per skill (4 cm: B at 3.5 cm passes, C at 4.125 cm does not), and per pair, which wins
    by_skill = MDESet.load(tmp_path, "rod-in-box", dmax={"pick": 0.04}, complete=False)
    assert by_skill.precondition("pick", "simulator", states, params).tolist() == [True, True, False, True, True,
                                                                                   False]
    assert by_skill.precondition("lift-and-drop", "simulator", states, params).tolist() == [True] * 5 + [False]
    by_pair = MDESet.load(tmp_path, "rod-in-box", dmax={"pick": 0.5, "pick__simulator": 0.023}, complete=False)
    assert by_pair.precondition("pick", "simulator", states, params).tolist() == [True, False, False, False, True,
                                                                                  False]
    # strictly below: at A every ReLU is 0, so it predicts exactly FLOOR (0.01), and dmax FLOOR refuses it
    at_a = MDESet.load(tmp_path, "rod-in-box", dmax={"pick": FLOOR}, complete=False)
    assert at_a.precondition("pick", "simulator", states[:1], params[:1]).tolist() == [False]
    # one state as a 1-D vector
    assert ms.precondition("pick", "simulator", states[3], params[3]).tolist() == [True]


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
    with pytest.raises(MDELoadError, match=r"field .schema_version.: this tool reads schema version \d+; .*\(got 999\); retrain") as e:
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
    with pytest.raises(MDELoadError, match="sha256"):  # refused before it is parsed
        MDE.load(d / "pick__simulator")
    # a pickle whose digest is recorded too: the parser refuses it, unread
    meta_path = d / "pick__simulator" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["weights"]["sha256"]["weights.safetensors"] = sha256_file(w)
    meta_path.write_text(json.dumps(meta))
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
