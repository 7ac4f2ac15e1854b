"""`pipe compare`: two evaluations of the same held-out trials side by side, with exact tests."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands.app import app


@app.command("compare", short_help="Two evaluations of the same held-out trials, with exact tests.")
def compare_cmd(
    a: Path = typer.Argument(..., metavar="EVAL_A", help="Evaluation directory written by `pipe eval --out`.",
                             show_default=False),
    b: Path = typer.Argument(..., metavar="EVAL_B", help="Another one, evaluated with the same --seed (so its "
                             "trials start where A's do).", show_default=False),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table."),
) -> None:
    """Compare two evaluations trial by trial, per task and method, on the trials both ran (same seed):
    successes and the trials only one side failed, with McNemar's exact test on those discordant pairs;
    steps trusted and wrong (and of those, steps another model got right), with Fisher's exact test;
    and median planning time. A p-value well above 0.05 says the two are not told apart by these
    trials: run more (`pipe eval --trials N` on the same --out resumes)."""
    from pipeline.evaluate.compare import compare_trials, evaluation_trials, require_shared, trusted_and_wrong_text

    trials_a, trials_b = evaluation_trials(a), evaluation_trials(b)
    rows = require_shared(compare_trials(trials_a, trials_b), str(a), str(b))
    ran_a, ran_b = ({(t["task"], t["method"]) for t in ts} for ts in (trials_a, trials_b))
    alone = {"a": sorted(ran_a - ran_b), "b": sorted(ran_b - ran_a)}  # no row: the other side never ran them
    if as_json:
        print(json.dumps({"a": str(a), "b": str(b), "rows": rows,
                          "only_in_a": [list(k) for k in alone["a"]], "only_in_b": [list(k) for k in alone["b"]]}))
        return
    table = Table(title=f"A: {a}\nB: {b}", caption="p: two-sided exact tests (success: McNemar on the trials "
                  "one side alone failed; trusted and wrong: Fisher on those steps and the rest; in brackets, "
                  "wrong steps another model got right)")
    for col in ("task", "method", "", "success", "failed alone", "trusted and wrong", "median plan s"):
        table.add_column(col, overflow="fold")
    for r in rows:
        for i, side in enumerate("AB"):
            n, k = r["trials"], r["successes"][i]
            table.add_row(r["task"] if i == 0 else "", r["method"] if i == 0 else "", side, f"{k}/{n}",
                          str(len(r[f"failed_only_in_{side.lower()}"])), trusted_and_wrong_text(r, i),
                          f"{r['planning_time_s_median'][i]:.3f}")
        table.add_row("", "", "p", f"{r['success_p']:.2g}", "", f"{r['trusted_and_wrong_p']:.2g}", "",
                      end_section=True)
    console = Console()
    console.print(table)
    if a.resolve() == b.resolve():
        console.print("[yellow]A and B are the same evaluation directory[/yellow]")
    for side, keys in alone.items():
        if keys:
            console.print(f"[yellow]only {side.upper()} ran {', '.join(f'{t} {m}' for t, m in keys)}: not "
                          f"compared[/yellow]")
    for r in rows:
        if any(r["unshared"]):
            n = r["trials"]
            console.print(f"[yellow]{r['task']} {r['method']}: compared on the {n} trial{'s' * (n != 1)} both ran; "
                          f"left out {r['unshared'][0]} of A's and {r['unshared'][1]} of B's (run with other "
                          f"--trials, or not finished: rerun its `pipe eval` to complete it)[/yellow]")
    for r in rows:
        for side in ("a", "b"):
            if r[f"failed_only_in_{side}"]:
                console.print(f"{r['task']} {r['method']}: only {side.upper()} failed trials "
                                f"{', '.join(map(str, sorted(r[f'failed_only_in_{side}'])))}")
