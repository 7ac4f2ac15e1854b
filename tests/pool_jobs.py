"""Jobs for process-pool tests: top-level and light, so spawned workers import them quickly."""

import os
import time


def finish_or_interrupt(spec: tuple[str, float]) -> str:
    """Sleep, then return the name, or raise KeyboardInterrupt as a Ctrl-C inside the job would."""
    name, delay = spec
    time.sleep(delay)
    if name == "interrupt":
        raise KeyboardInterrupt
    return name


def mark_then_finish(spec: tuple[str, float, str]) -> str:
    """Leave a file named after the job in the folder as it starts (so a test knows it runs), sleep,
    then return the name."""
    from pathlib import Path

    name, delay, folder = spec
    (Path(folder) / name).touch()
    time.sleep(delay)
    return name


def slow_fake_episode(spec):
    """collect's episode job without the world: a real episode file after a short wait, and its
    manifest entry (for a real Ctrl-C arriving while two workers are busy). Episodes after the fourth
    wait FAKE_EPISODE_TAIL_S when set, so a loaded machine cannot finish the run before the signal."""
    from pathlib import Path

    from test_view import make_episode

    from pipeline.runs.schemas import episode_file

    time.sleep(0.3 if spec.index < 4 else float(os.environ.get("FAKE_EPISODE_TAIL_S", "0.3")))
    sha = make_episode(Path(spec.run_dir) / episode_file(spec.index), spec.task, seed=spec.index)
    return {"episode": spec.index, "file": episode_file(spec.index), "task": spec.task, "seed": spec.seed,
            "planner": spec.method, "n_transitions": 2, "plan_found": True, "goal_reached": False, "sha256": sha}
