"""What each collection round's episodes taught the MDEs: per task, skill and model, the labels its
transitions gave and how many of them say the model was wrong.

A round whose episodes all go where the MDEs already trust the cheap models labels no failure, and
MDEs retrained on it can forget the failure region earlier rounds found (docs/results.md); this
count shows it at a glance. Read from a dataset built on every round's episodes (OUT/ROUND_k/data),
observed rows only (augmented copies repeat them).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from pipeline.augment.tables import load_table, read_dataset
from pipeline.curve import episode_number


@dataclass(frozen=True)
class RoundLabels:
    collection: str  # "rounds" or "one-shot" (its episodes of the same numbers)
    task: str
    skill: str
    model: str
    round: int
    labels: int  # transitions of that round's episodes, each labelling this model
    wrong: int  # of them, where the model's prediction was wrong (the judge's verdict)


def round_labels(data_dir: Path, firsts: dict[str, list[int]], collection: str) -> list[dict]:
    """Labels per task, pair and round in the dataset at `data_dir`; round k of a task holds the
    episodes numbered firsts[task][k] up to (not including) firsts[task][k + 1]."""
    dataset = read_dataset(data_dir)
    out = []
    for name, pair in sorted(dataset["pairs"].items()):
        table = load_table(data_dir, name, dataset)
        observed = table[table["augmentation"] == "none"]
        for task in sorted(set(observed["task"]) & set(firsts)):
            mine = observed[observed["task"] == task]
            numbers = mine["source_episode"].map(episode_number)
            bounds = firsts[task]
            for k in range(len(bounds) - 1):
                rows = mine[(numbers >= bounds[k]) & (numbers < bounds[k + 1])]
                out.append(asdict(RoundLabels(collection, task, pair["skill"], pair["model"], k, len(rows),
                                              int(rows["wrong"].sum()))))
    return out


def labels_table(rows: list[dict]) -> list[str]:
    """Markdown lines: one row per task, pair and collection, `wrong/labels` per round."""
    if not rows:
        return []
    rounds = sorted({r["round"] for r in rows})
    cells: dict[tuple, dict[int, str]] = {}
    for r in rows:
        key = (r["task"], r["skill"], r["model"], r["collection"])
        cells.setdefault(key, {})[r["round"]] = f"{r['wrong']}/{r['labels']}"
    head = "| task | skill | model | collection | " + " | ".join(f"round {k}" for k in rounds) + " |"
    lines = [head, "|" + "---|" * (4 + len(rounds))]
    for key in sorted(cells):
        lines.append("| " + " | ".join(key) + " | " + " | ".join(cells[key].get(k, "-") for k in rounds) + " |")
    return lines
