"""Job seeds derived from (base seed, stream, task, index) with numpy's SeedSequence.

Collection and evaluation draw from different streams, so evaluation trials are held-out starts
that collection never uses, and no seed depends on worker count or order.
"""

from __future__ import annotations

import numpy as np

from planner.constants import TASKS

STREAMS = {"collect": 0, "eval": 1}


def job_seed(base_seed: int, stream: str, task: str, index: int) -> int:
    """A 31-bit seed for job `index` of `task` in `stream` ("collect" or "eval")."""
    ss = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(STREAMS[stream], TASKS.index(task), int(index)))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)
