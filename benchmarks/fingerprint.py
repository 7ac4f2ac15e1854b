"""Fingerprints of the simulator model's predictions and the world's episodes, to check that a change
to the code leaves the physics results untouched, bit for bit.

    ./run python benchmarks/fingerprint.py [--seeds 3] [--out fp.json]

Simulator: predicted states (and termination) for the (state, params) pairs met along the reference
plan of the first seeds, every skill of both tasks. World: per seed and task, every skill's observed
and true next state, termination, simulated time and every recorded frame (/tf poses, joint
positions and velocities). Each item is a sha256 of the exact float64 bytes; two runs agree only if
every number agrees.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import struct

import numpy as np

from planner.constants import TASKS
from planner.models.simulator import SimulatorModel
from planner.reference_plan import run_reference_plan
from planner.skills import generate
from planner.tasks import Task
from planner.world.world import PybulletWorld
from arguments import count, json_file, new_file  # benchmarks/ is on the path when a script runs


def _floats(xs) -> bytes:
    xs = [float(x) for x in xs]
    return struct.pack(f"<{len(xs)}d", *xs)


def frame_bytes(f) -> bytes:
    parts = [_floats([f.t])]
    for name in sorted(f.poses):
        pos, q = f.poses[name]
        parts.append(name.encode() + _floats([*pos, *q]))
    parts.append(_floats(f.joint_positions) + _floats(f.joint_velocities))
    return b"".join(parts)


def world_fingerprints(seeds: int) -> dict[str, str]:
    out = {}
    with PybulletWorld(record=True) as world:
        for name in TASKS:
            task = Task(name)
            for seed in range(seeds):
                run = run_reference_plan(world, task, seed)
                h = hashlib.sha256()
                for fr in world.start_frames:
                    h.update(frame_bytes(fr))
                for o in run.outcomes:
                    i = o.info
                    h.update(o.skill.encode() + _floats(o.params) + bytes([o.terminated]))
                    h.update(_floats([i.exec_time_s, i.t_start, i.t_end]) + _floats(i.true_state.vec))
                    for fr in i.frames:
                        h.update(frame_bytes(fr))
                h.update(_floats(run.final_true.vec) + bytes([run.goal_reached]))
                out[f"world/{name}/seed{seed}"] = h.hexdigest()[:16]
    return out


def simulator_pairs(task: Task, seeds: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(skill, observed state, params): the reference plan's states with a few candidates each."""
    pairs = []
    with PybulletWorld(record=False) as world:
        for seed in range(seeds):
            obs = world.reset(task, seed)
            rng = np.random.default_rng(seed + 100)
            for skill in task.skills:
                cands = generate(task, skill, obs, rng, n=2)
                if not cands:
                    break
                for a in cands:
                    pairs.append((skill, obs.vec.copy(), np.asarray(a, dtype=float)))
                obs, _ = world.execute(skill, cands[0])
    return pairs


def simulator_fingerprints(seeds: int) -> dict[str, str]:
    out = {}
    for name in TASKS:
        task = Task(name)
        pairs = simulator_pairs(task, seeds)
        model = SimulatorModel(task)
        h_all = hashlib.sha256()
        for k, (skill, s, a) in enumerate(pairs):
            pred = model.predict_batch(skill, s[None], a[None])[0]
            b = _floats(pred) + bytes([model.last_terminated[0]])
            h_all.update(b)
            out[f"sim/{name}/{k:02d}-{skill}"] = hashlib.sha256(b).hexdigest()[:16]
        # the same pairs as one batch, to cover state carried from one prediction to the next
        for skill in task.skills:
            rows = [(s, a) for sk, s, a in pairs if sk == skill]
            if rows:
                pred = model.predict_batch(skill, np.stack([s for s, _ in rows]), np.stack([a for _, a in rows]))
                out[f"sim/{name}/batch-{skill}"] = hashlib.sha256(pred.tobytes()).hexdigest()[:16]
        out[f"sim/{name}/all"] = h_all.hexdigest()[:16]
        model.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=count(1), default=3, help="episode seeds whose states and predictions are hashed")
    ap.add_argument("--out", type=new_file, default=None, help="write the fingerprints as JSON here")
    ap.add_argument("--compare", type=json_file, default=None, metavar="FILE",
                    help="a JSON file from an earlier run to compare with (read before --out is written)")
    args = ap.parse_args()
    fp = {**simulator_fingerprints(args.seeds), **world_fingerprints(args.seeds)}
    for k, v in fp.items():
        print(f"{k:<40} {v}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(fp, f, indent=1, sort_keys=True)
    if args.compare is not None:
        ref = args.compare
        diff = sorted(k for k in set(ref) | set(fp) if ref.get(k) != fp.get(k))
        print(f"compared with the reference: {len(fp) - len(diff)} of {len(set(ref) | set(fp))} equal")
        for k in diff:
            print(f"  DIFFERS {k}: {ref.get(k)} -> {fp.get(k)}")
        raise SystemExit(1 if diff else 0)


if __name__ == "__main__":
    main()
