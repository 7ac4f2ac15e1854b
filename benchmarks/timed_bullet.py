"""pybullet as the controller sees it, with the CPU time inside stepSimulation summed up: the
benchmarks swap it in to split a rollout's time into physics and everything else."""

from __future__ import annotations

import time

from planner.world.bullet import p


class TimedBullet:
    def __init__(self) -> None:
        self.inside = 0.0

    def __getattr__(self, name):
        return getattr(p, name)

    def stepSimulation(self, *args, **kw):
        t0 = time.process_time()
        p.stepSimulation(*args, **kw)
        self.inside += time.process_time() - t0
