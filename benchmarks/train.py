"""Benchmark: augment + train all MDEs on synthetic data of the paper's size.

Assumptions (the paper gives only episode counts, 26 RodInBox + 17 RodInDrawer):
- a RodInBox episode executes 2 Pick and 2 LiftAndDrop (one regrasp/redrop each);
- a RodInDrawer episode executes 2 OpenDrawer, 3 Pick and 3 LiftAndDrop;
- every transition carries predictions of the task's models (TASK_MODELS): RodInBox
  simulator + analytical-pick-place, RodInDrawer all three.
That gives ~100 Pick / LiftAndDrop and ~34 OpenDrawer transitions per model before
augmentation (the analytical-drawer pairs see only drawer episodes: 51 / 51 / 34),
and n_noise = 20 noisy copies -> about 1,500-3,500 rows per pair.

Run: ./run python -m benchmarks.train [--n-noise 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the project importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from pipeline.augment.source import EpisodeTransitions
from pipeline.augment.config import AugmentConfig
from pipeline.augment.tables import build_tables
from pipeline.train.trainer import summary_rows, train_all
from planner.constants import (
    BOX_CENTER, BOX_ROD_X, BOX_ROD_Y, DMAX, DRAWER_FRONT_Y_CLOSED, DRAWER_ROD_X, DRAWER_ROD_Y, EE_START,
    ROD_HEIGHT, ROD_YAW, TASK_MODELS, Z_FREE,
)
from planner.features import features
from planner.mde import MDESet
from planner.records import ModelPrediction, Transition
from planner.state import STATE_DIM, State
from arguments import count, out_folder  # benchmarks/ is on the path when a script runs

BOX_PLAN = ("pick", "lift-and-drop", "pick", "lift-and-drop")
DRAWER_PLAN = ("open-drawer", "open-drawer", "pick", "lift-and-drop", "pick", "lift-and-drop", "pick", "lift-and-drop")


def _deviation(skill: str, model: str, f: np.ndarray, rng: np.random.Generator) -> float:
    """A plausible deviation (m) from the features: analytical models break far from the rod they assume."""
    d_near = min(f[0], f[1])
    base = {"simulator": 0.006, "analytical-pick-place": 0.01, "analytical-drawer": 0.02}[model]
    if skill == "pick":
        extra = 0.08 * (d_near > 0.06) if model != "simulator" else 0.02 * (d_near > 0.08)
    elif skill == "lift-and-drop":
        extra = 0.06 * (model == "analytical-drawer") + 0.03 * (f[2] < 0.05)
    else:  # open-drawer: only the drawer model knows the drawer moves
        extra = 0.0 if model == "analytical-drawer" else 0.12 + 0.3 * abs(f[3 + 4] - f[3 + 1])
    return float(base + extra + abs(rng.normal(0, 0.004)))


def _params(skill: str, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if skill == "pick":
        rod = s[4:8] if rng.random() < 0.5 else s[8:12]
        off = rng.choice([0.0, 0.0825, -0.0825]) + rng.normal(0, 0.01)
        yaw = rod[3] + math.pi / 2
        return np.array([rod[0] - off * math.sin(rod[3]), rod[1] + off * math.cos(rod[3]), rod[2], yaw])
    if skill == "lift-and-drop":
        r = 0.0172 * rng.random()
        a = rng.uniform(0, 2 * math.pi)
        return np.array([BOX_CENTER[0] + r * math.cos(a), BOX_CENTER[1] + r * math.sin(a), Z_FREE, rng.uniform(0.03, 0.23)])
    front = s[13:16]
    return np.array([front[0] + 0.01, front[1] + 0.02, front[2] + 0.03, math.pi / 2, front[1] - rng.uniform(0.14, 0.17)])


def synthetic_episode(index: int, task: str, seed: int) -> EpisodeTransitions:
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    xr, yr = (BOX_ROD_X, BOX_ROD_Y) if task == "rod-in-box" else (DRAWER_ROD_X, DRAWER_ROD_Y)
    rods = [[rng.uniform(*xr), rng.uniform(*yr), ROD_HEIGHT / 2, rng.uniform(*ROD_YAW)] for _ in range(2)]
    drawer = (0.40, DRAWER_FRONT_Y_CLOSED, 0.045) if task == "rod-in-drawer" else (0.0, 0.0, 0.0)
    s = State.from_parts([*EE_START, 0.0], rods[0], rods[1], 0.07, drawer).vec.copy()
    plan = BOX_PLAN if task == "rod-in-box" else DRAWER_PLAN
    transitions = []
    for i, skill in enumerate(plan):
        a = _params(skill, s, rng)
        f = features(s[None], a[None])[0]
        after = s.copy()
        after[0:3] = a[0:3] if skill != "open-drawer" else (a[0], a[4], a[2])
        preds = [
            ModelPrediction(m, after.copy(), _deviation(skill, m, f, rng), 1e-3) for m in TASK_MODELS[task]
        ]
        transitions.append(Transition(i, skill, a, s.copy(), after, True, 5.0, 5.0 * i, 5.0 * (i + 1), preds))
        s = after
        s[4:6] += rng.normal(0, 0.02, 2)  # things move between skills
    return EpisodeTransitions(f"{task}-{index:03d}", task, transitions)


def synthetic_dataset(n_box: int = 26, n_drawer: int = 17, seed: int = 0) -> list[EpisodeTransitions]:
    return [synthetic_episode(i, "rod-in-box", seed) for i in range(n_box)] + [
        synthetic_episode(n_box + i, "rod-in-drawer", seed) for i in range(n_drawer)
    ]


def time_precondition(mdes: MDESet, skill: str, model: str, n: int = 64, reps: int = 2000) -> float:
    """Median seconds of one precondition call on a batch of n."""
    rng = np.random.default_rng(0)
    states = rng.normal(0.3, 0.1, size=(n, STATE_DIM))
    n_params = mdes.get(skill, model).x_mean.shape[0] - 3
    params = rng.normal(0.2, 0.1, size=(n, n_params))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        mdes.precondition(skill, model, states, params)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-noise", type=count(0), default=AugmentConfig().n_noise, help="noisy copies of each transition")
    ap.add_argument("--seed", type=count(0), default=0, help="seed of the synthetic episodes, augmentation and training")
    ap.add_argument("--out", type=out_folder, default=None, help="keep outputs here (default: a temp dir)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        eps = synthetic_dataset(seed=args.seed)
        t0 = time.perf_counter()
        ds = build_tables(eps, root / "DATA", AugmentConfig(seed=args.seed, n_noise=args.n_noise))
        t_aug = time.perf_counter() - t0
        t1 = time.perf_counter()
        metrics = train_all(root / "DATA", root / "MDES", seed=args.seed)
        t_train = time.perf_counter() - t1
        print(f"episodes: {len(eps)} (26 rod-in-box + 17 rod-in-drawer), n_noise={args.n_noise}")
        print("split episodes: " + ", ".join(f"{k}={len(v)}" for k, v in ds["splits"].items()))
        print(f"augment (build_tables): {t_aug:.2f} s")
        print(f"{'pair':42s} {'obs':>4s} {'train':>6s} {'val':>4s} {'test':>4s} {'ep':>4s} {'best':>4s} "
              f"{'MAE cm':>7s} {'prec':>5s} {'rec':>5s} {'time s':>7s}")
        for r in summary_rows(metrics):
            obs = sum(ds["pairs"][r["pair"]]["transitions"].values())
            fmt = lambda v: "  -  " if v is None else f"{v:5.2f}"
            print(f"{r['pair']:42s} {obs:4d} {r['n_train']:6d} {r['n_val']:4d} {r['n_test']:4d} {r['epochs_run']:4d} "
                  f"{r['best_epoch']:4d} {r['test_mae_cm']:7.2f} {fmt(r['precision'])} {fmt(r['recall'])} "
                  f"{r['train_time_s']:7.2f}")
        print(f"train_all total: {t_train:.2f} s (sum of per-pair fits {sum(r['train_time_s'] for r in summary_rows(metrics)):.2f} s)")
        for task in DMAX:
            mdes = MDESet.load(root / "MDES", task)
            for skill, model in sorted(mdes.mdes):
                t = time_precondition(mdes, skill, model)
                print(f"precondition {task:14s} {skill + '__' + model:42s} batch 64: {t * 1e3:.3f} ms (median)")


if __name__ == "__main__":
    main()
