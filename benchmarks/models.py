"""Model speed: median wall time per prediction for each model and skill, and an MDE precondition
on a batch of 64.

    ./run python benchmarks/models.py [--states 8]

Targets on one core: analytical <= 50 us, simulator <= 0.15 s per skill rollout, a precondition on
a batch of 64 <= 0.2 ms.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from planner.models.base import make_model
from planner.skills import generate
from planner.tasks import Task
from planner.world.world import PybulletWorld

PRECONDITION_TARGET_S = 0.2e-3  # median of MDESet.precondition on a batch of 64 (was a test, now measured here)


def states_per_skill(task: Task, n: int) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Real (state, params) pairs met along the reference plan of n seeds."""
    out: dict[str, list] = {s: [] for s in task.skills}
    with PybulletWorld(record=False) as world:
        for seed in range(n):
            obs = world.reset(task, seed)
            rng = np.random.default_rng(seed)
            for skill in task.skills:
                cands = generate(task, skill, obs, rng, n=1)
                if not cands:
                    break
                out[skill].append((obs.vec, cands[0]))
                obs, _ = world.execute(skill, cands[0])
    return out


def time_model(model, skill, pairs, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        for s, a in pairs:
            t0 = time.perf_counter()
            model.predict_batch(skill, s[None], a[None])
            ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def precondition_time(task: Task, pairs) -> float | None:
    """Train a tiny MDE on random data and time its precondition on a batch of 64."""
    try:
        from planner.mde import MDESet
        from planner.records import ModelPrediction, Transition
        from pipeline.augment.source import EpisodeTransitions
        from pipeline.augment.tables import build_tables
        from pipeline.train.trainer import TrainConfig, train_all
    except ImportError:
        return None
    skill = task.skills[0]
    rng = np.random.default_rng(0)
    eps = []
    for e in range(6):
        trs = []
        for i, (s, a) in enumerate(pairs * 4):
            preds = [ModelPrediction(m, s, float(rng.uniform(0, 0.1)), 0.0) for m in task.models]
            trs.append(Transition(i, skill, a, s, s, True, 1.0, 0.0, 1.0, preds))
        eps.append(EpisodeTransitions(f"ep{e}", task.name, trs))
    with tempfile.TemporaryDirectory() as d:
        build_tables(eps, Path(d) / "data", seed=0, n_noise=2)
        train_all(Path(d) / "data", Path(d) / "mdes", seed=0, config=TrainConfig(max_epochs=3), plots=False)
        mdes = MDESet.load(Path(d) / "mdes", task.name)
        states = np.stack([pairs[i % len(pairs)][0] for i in range(64)])
        params = np.stack([pairs[i % len(pairs)][1] for i in range(64)])
        for _ in range(50):  # warm-up
            mdes.precondition(skill, task.models[-1], states, params)
        ts = []
        for _ in range(2000):
            t0 = time.perf_counter()
            mdes.precondition(skill, task.models[-1], states, params)
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--states", type=int, default=6, help="seeds whose reference-plan states are used")
    args = ap.parse_args()
    print(f"{'task':<14} {'skill':<14} {'model':<22} {'median per prediction':>22}")
    for name in ("rod-in-box", "rod-in-drawer"):
        task = Task(name)
        pairs = states_per_skill(task, args.states)
        for model_name in task.models:
            model = make_model(model_name, task)
            repeat = 1 if model_name == "simulator" else 200
            for skill in task.skills:
                t = time_model(model, skill, pairs[skill], repeat)
                unit = f"{t * 1e6:.1f} us" if t < 1e-3 else f"{t:.3f} s"
                print(f"{name:<14} {skill:<14} {model_name:<22} {unit:>22}")
            close = getattr(model, "close", None)
            if close:
                close()
        pre = precondition_time(task, pairs[task.skills[0]])
        if pre is not None:
            verdict = "ok" if pre <= PRECONDITION_TARGET_S else "SLOWER than the 0.2 ms target"
            print(f"{name:<14} {'(precondition)':<14} {'MDE, batch of 64':<22} {pre * 1e3:>19.3f} ms  {verdict}")


if __name__ == "__main__":
    main()
