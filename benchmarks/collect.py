"""Collection speed: transitions per second with 1 and 2 workers on the same episodes, and where a
serial run's time goes (each model's predictions, the planner's own work, world execution, writing).

    ./run python benchmarks/collect.py [--task rod-in-box] [--episodes 12] [--recipe small]

Both runs are cold `pipe collect` processes, as a user starts them: the 2-worker figure includes
spawning the workers (each imports torch and pybullet and builds its models). Target: >= 1.7x on
2 cores. The time shares come from the serial run's files: per-model compute_time_s of every
transition and the plan's time_in_model_s; world execution is what remains of each episode's
wall_time_s after planning, predictions and the (re-measured) file writing.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pipeline.runs.reader import read_episode, read_frames
from pipeline.runs.writer import write_episode
from pipeline.runs.manifest import read_manifest
from planner.constants import TASKS
from arguments import count, recipe  # benchmarks/ is on the path when a script runs

PIPE = str(Path(sys.executable).with_name("pipe"))


def timed_collect(out: Path, task: str, episodes: int, recipe: str, workers: int) -> tuple[float, float]:
    """Wall seconds and CPU seconds (user + system, all the run's processes) of one cold run."""
    args = [PIPE, "collect", "--task", task, "--episodes", str(episodes), "--out", str(out), "--recipe", recipe,
            "--workers", str(workers), "--quiet"]
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, _children_cpu() - cpu0


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)  # waited-for descendants, pool workers included
    return r.ru_utime + r.ru_stime


def write_time(path: Path, scratch: Path) -> float:
    """How long write_episode takes for this episode's content (collection writes it once)."""
    ep, frames = read_episode(path), read_frames(path)
    t0 = time.perf_counter()
    write_episode(scratch, metadata=ep.metadata, frames=frames, transitions=ep.transitions, plan=ep.plan)
    return time.perf_counter() - t0


def time_shares(run: Path, scratch: Path) -> tuple[float, dict[str, float]]:
    """Total episode wall time of a run and seconds per phase (a model's predictions per model)."""
    entries, _ = read_manifest(run)
    phases: dict[str, float] = defaultdict(float)
    wall = 0.0
    for e in entries:
        path = run / e["file"]
        ep = read_episode(path)
        stats = ep.plan.stats.get("stats", {})
        in_models = stats.get("time_in_model_s", {})
        for model, s in in_models.items():
            phases[f"{model} predictions (planning)"] += s
        pred = 0.0
        for tr in ep.transitions:
            for p in tr.predictions:
                phases[f"{p.model} predictions (recording)"] += p.compute_time_s
                pred += p.compute_time_s
        planning = stats.get("planning_time_s", e.get("planning_time_s", 0.0))
        phases["planner search + preconditions"] += planning - sum(in_models.values())
        writing = write_time(path, scratch)
        phases["writing the episode file"] += writing
        phases["world execution (reset, skills, recording)"] += e["wall_time_s"] - planning - pred - writing
        wall += e["wall_time_s"]
    return wall, dict(phases)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="rod-in-box", choices=TASKS, help="the task whose episodes are collected")
    ap.add_argument("--episodes", type=count(2), default=12, help="episodes collected by each of the two runs "
                    "(at least 2: one episode cannot be shared by two workers)")
    ap.add_argument("--recipe", type=recipe, default="small", help="recipe name or TOML file (planning modes and limits)")
    args = ap.parse_args()
    console = Console()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-collect-") as tmp:
        tmp_dir = Path(tmp)
        speed = Table(title=f"pipe collect --task {args.task} --episodes {args.episodes} --recipe {args.recipe}")
        for col in ("workers", "wall s", "CPU s", "CPU/wall", "ep. s", "trans.", "tr/s", "speed-up"):
            speed.add_column(col, justify="right")
        base = None
        cpus: dict[int, float] = {}
        for workers in (1, 2):
            run = tmp_dir / f"w{workers}"
            wall, cpu = timed_collect(run, args.task, args.episodes, args.recipe, workers)
            cpus[workers] = cpu
            entries = read_manifest(run)[0]
            n = sum(e["n_transitions"] for e in entries)
            busy = sum(e["wall_time_s"] for e in entries)  # inside the workers: contention shows here
            rate = n / wall
            base = base or rate
            speed.add_row(str(workers), f"{wall:.1f}", f"{cpu:.1f}", f"{cpu / wall:.2f}", f"{busy:.1f}", str(n),
                          f"{rate:.2f}", f"{rate / base:.2f}x")
        console.print(speed)
        console.print(f"ep. s: the episodes' own wall times (they stretch when CPUs are shared); on 2 free cores "
                      f"the CPU times bound the 2-worker speed-up by {2 * cpus[1] / cpus[2]:.2f}x")
        console.print(f"2-worker target >= 1.7x; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} "
                      f"(it was {load0:.2f} before; others' work slows both runs)")
        total, phases = time_shares(tmp_dir / "w1", tmp_dir / "scratch.mcap")
        share = Table(title=f"where the serial run's episode time goes ({total:.1f} s over {args.episodes} episodes)")
        share.add_column("phase")
        share.add_column("s", justify="right")
        share.add_column("share", justify="right")
        for name, s in sorted(phases.items(), key=lambda kv: -kv[1]):
            share.add_row(name, f"{s:.3f}", f"{s / total:.2%}")
        console.print(share)


if __name__ == "__main__":
    main()
