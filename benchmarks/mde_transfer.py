"""How each collection's MDEs judge the other collections' transitions: of the executed rows (not
augmented) that other runs collected, how many a model got right the MDE distrusts (its prediction at
or above the task's dmax, so the planner falls back to a slower model there) and how many it got
wrong the MDE trusts. The measurement behind docs/results.md's account of collection seed 2030.

    ./run python benchmarks/mde_transfer.py --collection A/mdes A/data --collection B/mdes B/data ...
        [--pairs lift-and-drop__analytical-pick-place,...] [--task rod-in-drawer]

Each --collection is an MDE set and the tables it was trained on (`pipe train DATA --out MDES`). A
set is judged on the rows of every other collection's tables, less the rows its own tables hold
(collections of one seed share their first round's episodes), each row once. With the planner's own
loading: each pair's dmax is the one `pipe train` chose for the task, as planning uses it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
from rich.console import Console
from rich.table import Table

from pipeline.augment.tables import load_table, read_dataset
from planner.constants import TASK_MODELS, TASK_SKILLS, TASKS
from planner.mde import MDESet
from planner.errors import UserError
from planner.pairs import pair_name


def real_rows(data: Path, pair: str, dataset: dict) -> pd.DataFrame:
    """A pair's executed rows of every split, without the augmented copies."""
    if pair not in dataset["pairs"]:
        return pd.DataFrame()
    table = load_table(data, pair, dataset)
    return table[table["augmentation"] == "none"]


def judged(mdes: MDESet, pair: tuple[str, str], rows: pd.DataFrame) -> tuple[int, int, int, int]:
    """(right rows distrusted, right rows, wrong rows trusted, wrong rows) of one task's rows."""
    mde = mdes.mdes[pair]
    trusted = mde.predict(rows[list(mde.feature_names)].to_numpy()) < mdes.dmax[pair]
    wrong = rows["wrong"].to_numpy(dtype=bool)
    return int((~trusted & ~wrong).sum()), int((~wrong).sum()), int((trusted & wrong).sum()), int(wrong.sum())


def transfer(collections: list[tuple[Path, Path]], pairs: list[str] | None, tasks: list[str]) -> list[dict]:
    """One row per collection, task and (skill, model) pair the task plans with."""
    datasets = [read_dataset(data) for _, data in collections]  # each checked once, as `pipe train` reads it
    sets = {(i, task): MDESet.load(mdes, task) for i, (mdes, _) in enumerate(collections) for task in tasks}
    read: dict[str, list[pd.DataFrame]] = {}  # a pooled pair's table serves both tasks: read (and hashed) once
    out = []
    for task in tasks:
        for skill in TASK_SKILLS[task]:
            for model in TASK_MODELS[task]:
                name = pair_name(skill, model)
                if pairs and name not in pairs:
                    continue
                if name not in read:
                    read[name] = [real_rows(data, name, ds) for (_, data), ds in zip(collections, datasets)]
                tables = [t[t["task"] == task] if len(t) else t for t in read[name]]
                for i, (mdes, _) in enumerate(collections):
                    others = [t for j, t in enumerate(tables) if j != i and len(t)]
                    if not others:
                        continue
                    key = [*sets[i, task].mdes[(skill, model)].feature_names, "deviation"]
                    rows = pd.concat(others).drop_duplicates(subset=key)
                    if len(tables[i]):  # rows of episodes this set was trained on too
                        own = set(map(tuple, tables[i][key].to_numpy()))
                        rows = rows[[tuple(r) not in own for r in rows[key].to_numpy()]]
                    d_right, right, t_wrong, wrong = judged(sets[i, task], (skill, model), rows)
                    out.append({"mdes": str(mdes), "task": task, "pair": name,
                                "dmax": sets[i, task].dmax[(skill, model)], "right_distrusted": d_right,
                                "right": right, "wrong_trusted": t_wrong, "wrong": wrong})
    return out


def _pair_list(text: str) -> list[str]:
    names = [p.strip() for p in text.split(",") if p.strip()]
    known = {pair_name(s, m) for t in TASKS for s in TASK_SKILLS[t] for m in TASK_MODELS[t]}
    unknown = [n for n in names if n not in known]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"unknown pair {', '.join(unknown) or text!r}; pairs are "
                                         f"<skill>__<model>, e.g. lift-and-drop__simulator")
    return names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--collection", nargs=2, type=Path, action="append", required=True, metavar=("MDES", "DATA"),
                    help="an MDE set and the tables it was trained on; give two or more")
    ap.add_argument("--pairs", type=_pair_list, help="comma-separated <skill>__<model> pairs (default: all)")
    ap.add_argument("--task", choices=TASKS, help="one task (default: both)")
    args = ap.parse_args()
    if len(args.collection) < 2:
        ap.error("give two or more --collection MDES DATA: each is judged on the others' rows")
    try:
        rows = transfer([tuple(c) for c in args.collection], args.pairs, [args.task] if args.task else list(TASKS))
    except UserError as e:
        ap.error(str(e))
    table = Table(title="each MDE set on the other collections' executed rows",
                  caption="distrusted: prediction >= dmax (the planner falls back to a slower model); "
                  "trusted: prediction < dmax")
    for col in ("MDE set", "task", "pair", "dmax", "right rows distrusted", "wrong rows trusted"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(r["mdes"], r["task"], r["pair"], f"{r['dmax']:.3f}", f"{r['right_distrusted']}/{r['right']}",
                      f"{r['wrong_trusted']}/{r['wrong']}")
    Console().print(table)


if __name__ == "__main__":
    main()
