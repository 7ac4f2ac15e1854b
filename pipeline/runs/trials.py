"""An evaluation directory's trials.jsonl: one JSON object per finished trial, appended as it ends."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline import atomic
from pipeline.runs.schemas import TrialLine, validate

TRIALS = "trials.jsonl"


def read_trials(out: Path) -> list[dict]:
    """The trials of an evaluation directory. A cut line (a crash while appending) is skipped, and its
    trial runs again on resume; a line that parses but breaks the TrialLine schema is refused."""
    path = Path(out) / TRIALS
    if not path.exists():
        return []
    trials = []
    for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        try:
            t = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            continue
        validate(TrialLine, t, path, "delete that line to run its trial again", line=n)
        trials.append(t)
    return trials


def append_trial(out: Path, trial: dict) -> None:
    atomic.append_line(Path(out) / TRIALS, json.dumps(trial))
