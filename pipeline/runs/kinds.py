"""What kind of directory a path already is, told by the files each stage writes at its top, so that
an --out of one stage never writes into another stage's directory (trials into a run, episodes into
an evaluation)."""

from __future__ import annotations

from pathlib import Path

from pipeline.runs.manifest import MANIFEST
from pipeline.runs.run_dir import RUN_INFO
from pipeline.runs.schemas import DATASET_FILE, EPISODES, EVAL_INFO, METRICS_FILE, RESULTS_FILE, TABLES_DIR
from pipeline.runs.trials import TRIALS

MARKERS: dict[str, tuple[str, ...]] = {
    "run": (RUN_INFO, MANIFEST, EPISODES),
    "dataset": (DATASET_FILE, TABLES_DIR),
    "MDE": (METRICS_FILE,),
    "evaluation": (TRIALS, EVAL_INFO, RESULTS_FILE),
}
NAMES = {"run": "a run", "dataset": "a dataset", "MDE": "an MDE", "evaluation": "an evaluation"}


def other_kind(path: Path, kind: str) -> tuple[str, str] | None:
    """(kind, marker) of the first other stage's file at the top of `path`, or None."""
    for other, names in MARKERS.items():
        if other != kind:
            for name in names:
                if (Path(path) / name).exists():
                    return other, name
    return None
