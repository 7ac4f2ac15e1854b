"""The paper's real-robot results (10 trials per method and task), from the authors' public data."""

from __future__ import annotations

# (plan found, successes) out of 10; "analytical-only" is the better of the two analytical baselines
PAPER_RESULTS = {
    "rod-in-box": {"ours": (10, 9), "one-queue": (10, 7), "random-model": (10, 4), "simulator-only": (10, 9),
                   "analytical-only": (10, 3)},
    "rod-in-drawer": {"ours": (10, 9), "one-queue": (8, 7), "random-model": (10, 5), "simulator-only": (4, 3),
                      "analytical-only": (0, 0)},
}
PAPER_TRIALS = 10
