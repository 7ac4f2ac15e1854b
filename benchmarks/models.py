"""Model speed: median time per prediction for each model and skill, beside the simulator's physics
floor, and an MDE precondition on a batch of 64.

    ./run python benchmarks/models.py [--states 6] [--repeat 2]

Times are CPU seconds of this process (time.process_time), so that other work on a shared machine
does not inflate them; pybullet in DIRECT mode and these models are single-threaded. The MDE
precondition is timed in wall seconds (torch may use several threads).

For the simulator, beside the median time per prediction:
  floor      the same scene, set to the prediction's start state with the motors holding it, stepped
             bare (stepSimulation alone) for the same number of steps as the rollout;
  physics    the time the rollout itself spends inside stepSimulation (contacts of the grasp and
             the drop make its steps dearer than the resting scene's floor);
  x floor, x physics   the time per prediction divided by each.

Targets on one core: analytical <= 50 us, simulator <= 0.15 s per skill rollout and within 1.5x of its
physics, a precondition on a batch of 64 <= 0.2 ms.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import planner.world.controller as controller_module
from planner.models.base import make_model
from planner.models.simulator import SimulatorModel
from planner.skills import holding
from planner.state import State
from planner.world.bullet import p
from planner.world.sync import write_state
from planner.skills import generate
from planner.tasks import Task
from planner.world.world import PybulletWorld
from arguments import count  # benchmarks/ is on the path when a script runs
from timed_bullet import TimedBullet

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
            t0 = time.process_time()
            model.predict_batch(skill, s[None], a[None])
            ts.append(time.process_time() - t0)
    return statistics.median(ts)


def simulator_floor(model: SimulatorModel, skill, pairs, repeat: int) -> tuple[float, float, float]:
    """Median (time per prediction, floor, physics inside the rollout) over the pairs; see the module
    docstring."""
    totals, floors, physics = [], [], []
    for _ in range(repeat):
        for s, a in pairs:
            t0 = time.process_time()
            model.predict_batch(skill, s[None], a[None])
            totals.append(time.process_time() - t0)
            n = model.ctl.total_steps  # the rollout's own controller: its steps alone
            timed = TimedBullet()  # the same rollout again, timing its physics
            controller_module.p = timed
            try:
                model.predict_batch(skill, s[None], a[None])
            finally:
                controller_module.p = p
            physics.append(timed.inside)
            model.fresh_scene()  # the start state again, motors holding it, then bare steps
            write_state(model.scene, model.ctl, State(s), holding(State(s)))
            cid = model.scene.client
            t0 = time.process_time()
            for _ in range(n):
                p.stepSimulation(physicsClientId=cid)
            floors.append(time.process_time() - t0)
    return statistics.median(totals), statistics.median(floors), statistics.median(physics)


def precondition_time(task: Task, pairs) -> float | None:
    """Train a tiny MDE on random data and time its precondition on a batch of 64."""
    try:
        from planner.mde import MDESet
        from planner.records import ModelPrediction, Transition
        from pipeline.augment.source import EpisodeTransitions
        from pipeline.augment.config import AugmentConfig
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
        build_tables(eps, Path(d) / "data", AugmentConfig(seed=0, n_noise=2))
        train_all(Path(d) / "data", Path(d) / "mdes", seed=0, config=TrainConfig(max_epochs=3), plots=False)
        mdes = MDESet.load(Path(d) / "mdes", task.name, complete=False)  # one skill's MDEs are enough to time
        states = np.stack([pairs[i % len(pairs)][0] for i in range(64)])
        params = np.stack([pairs[i % len(pairs)][1] for i in range(64)])
        for _ in range(50):  # warm-up
            mdes.precondition(skill, task.models[-1], states, params)
        ts = []
        for _ in range(2000):
            t0 = time.perf_counter()  # wall time: torch may use more than one thread
            mdes.precondition(skill, task.models[-1], states, params)
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)


def _t(t: float) -> str:
    return f"{t * 1e6:.1f} us" if t < 1e-3 else f"{t:.3f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", type=count(1), default=6, help="seeds whose reference-plan states are used")
    ap.add_argument("--repeat", type=count(1), default=1, help="passes over the simulator's states")
    args = ap.parse_args()
    print(f"{'task':<14} {'skill':<14} {'model':<22} {'per prediction':>15} {'floor':>9} {'x floor':>8} "
          f"{'physics':>9} {'x physics':>10}")
    for name in ("rod-in-box", "rod-in-drawer"):
        task = Task(name)
        pairs = states_per_skill(task, args.states)
        for model_name in task.models:
            model = make_model(model_name, task)
            for skill in task.skills:
                if not pairs[skill]:  # the reference plans of these seeds never reached the skill
                    print(f"{name:<14} {skill:<14} {model_name:<22} {'no states':>15} (give more --states)")
                    continue
                if isinstance(model, SimulatorModel):
                    t, floor, phys = simulator_floor(model, skill, pairs[skill], args.repeat)
                    extra = f"{_t(floor):>9} {t / floor:>7.2f}x {_t(phys):>9} {t / phys:>9.2f}x"
                else:
                    t = time_model(model, skill, pairs[skill], 200)
                    extra = f"{'-':>9} {'-':>8} {'-':>9} {'-':>10}"
                print(f"{name:<14} {skill:<14} {model_name:<22} {_t(t):>15} {extra}")
            close = getattr(model, "close", None)
            if close:
                close()
        pre = precondition_time(task, pairs[task.skills[0]]) if pairs[task.skills[0]] else None
        if pre is not None:
            verdict = "ok" if pre <= PRECONDITION_TARGET_S else "SLOWER than the 0.2 ms target"
            print(f"{name:<14} {'(precondition)':<14} {'MDE, batch of 64':<22} {pre * 1e3:>12.3f} ms  {verdict}")


if __name__ == "__main__":
    main()
