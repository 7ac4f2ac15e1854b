"""`pipe compare`: evaluations of the same held-out trials side by side in pairs, with exact tests, and
several pairs pooled."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands.app import app
from planner.errors import UserError


@app.command("compare", short_help="Evaluations of the same held-out trials, in pairs, with exact tests.")
def compare_cmd(
    evals: list[Path] = typer.Argument(..., metavar="EVAL_A EVAL_B",
                                       help="Evaluation directories written by `pipe eval --out`, in pairs: A, "
                                       "then B evaluated with the same --seed (so its trials start where A's "
                                       "do); further pairs (another collection seed's A and B, say) are "
                                       "compared each and then pooled.", show_default=False),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table: a pair's "
                                 "rows, or with several pairs each pair's and the pooled rows."),
) -> None:
    """Compare two evaluations trial by trial, per task and method, on the trials both ran (same seed):
    successes and the trials only one side failed, with McNemar's exact test on those discordant pairs;
    steps trusted and wrong (and of those, steps another model got right), with Fisher's exact test;
    and median planning time. With several pairs, each pair as above, then one pooled table: McNemar on
    the trials of every pair, and trusted and wrong by the exact test stratified by pair (the exact
    Cochran-Mantel-Haenszel test). A p-value well above 0.05 says the two are not told apart by these
    trials: run more (`pipe eval --trials N` on the same --out resumes), or another pair."""
    from pipeline.evaluate.compare import compare_trials, evaluation_trials, pool_comparisons, require_shared

    if len(evals) % 2:
        raise UserError(f"pipe compare: give evaluation directories in pairs (A B, then the next pair's A B); "
                        f"got {len(evals)}, the last without its B")
    pairs = [(evals[i], evals[i + 1]) for i in range(0, len(evals), 2)]
    trials = [(evaluation_trials(a), evaluation_trials(b)) for a, b in pairs]
    reports = []
    for (a, b), (trials_a, trials_b) in zip(pairs, trials):
        rows = require_shared(compare_trials(trials_a, trials_b), str(a), str(b))
        ran_a, ran_b = ({(t["task"], t["method"]) for t in ts} for ts in (trials_a, trials_b))
        reports.append({"a": str(a), "b": str(b), "rows": rows,  # no row for what the other side never ran
                        "only_in_a": [list(k) for k in sorted(ran_a - ran_b)],
                        "only_in_b": [list(k) for k in sorted(ran_b - ran_a)]})
    pooled = pool_comparisons(trials) if len(pairs) > 1 else None
    if as_json:
        print(json.dumps(reports[0] if pooled is None else {"pairs": reports, "pooled": pooled}))
        return
    console = Console()
    for i, ((a, b), report) in enumerate(zip(pairs, reports)):
        title = f"A: {a}\nB: {b}" if pooled is None else f"pair {i + 1} of {len(pairs)}\nA: {a}\nB: {b}"
        console.print(_table(title, report["rows"]))
        _notes(console, a, b, report)
    if pooled is not None:
        console.print(_table(f"all {len(pairs)} pairs (trusted and wrong: exact test stratified by pair)",
                             pooled, pairs=True))
        for r in pooled:
            if r["pairs"] < len(pairs):
                console.print(f"[yellow]{r['task']} {r['method']}: pooled over the {r['pairs']} of {len(pairs)} "
                              f"pairs that both ran it[/yellow]")


def _table(title: str, rows: list[dict], pairs: bool = False) -> Table:
    from pipeline.evaluate.compare import trusted_and_wrong_text

    caption = ("p: two-sided exact tests (success: McNemar on the trials one side alone failed; trusted and wrong: "
               f"{'the exact test stratified by pair' if pairs else 'Fisher'} on those steps and the rest; in brackets, wrong "
               "steps another model got right)")
    table = Table(title=title, caption=caption)
    for col in ("task", "method", "", "success", "failed alone", "trusted and wrong", "median plan s"):
        table.add_column(col, overflow="fold")
    for r in rows:
        for i, side in enumerate("AB"):
            failed_alone = r["only_b_succeeded"] if i == 0 else r["only_a_succeeded"]
            table.add_row(r["task"] if i == 0 else "", r["method"] if i == 0 else "", side,
                          f"{r['successes'][i]}/{r['trials']}", str(failed_alone), trusted_and_wrong_text(r, i),
                          f"{r['planning_time_s_median'][i]:.3f}")
        table.add_row("", "", "p", f"{r['success_p']:.2g}", "", f"{r['trusted_and_wrong_p']:.2g}", "",
                      end_section=True)
    return table


def _notes(console: Console, a: Path, b: Path, report: dict) -> None:
    """What a pair's table leaves out: the same directory twice, what one side alone ran, trials
    one side alone ran, and which trials only one side failed."""
    if a.resolve() == b.resolve():
        console.print("[yellow]A and B are the same evaluation directory[/yellow]")
    for side in ("a", "b"):
        if report[f"only_in_{side}"]:
            console.print(f"[yellow]only {side.upper()} ran {', '.join(f'{t} {m}' for t, m in report[f'only_in_{side}'])}: "
                          f"not compared[/yellow]")
    for r in report["rows"]:
        if any(r["unshared"]):
            n = r["trials"]
            console.print(f"[yellow]{r['task']} {r['method']}: compared on the {n} trial{'s' * (n != 1)} both ran; "
                          f"left out {r['unshared'][0]} of A's and {r['unshared'][1]} of B's (run with other "
                          f"--trials, or not finished: rerun its `pipe eval` to complete it)[/yellow]")
    for r in report["rows"]:
        for side in ("a", "b"):
            if r[f"failed_only_in_{side}"]:
                console.print(f"{r['task']} {r['method']}: only {side.upper()} failed trials "
                              f"{', '.join(map(str, sorted(r[f'failed_only_in_{side}'])))}")
