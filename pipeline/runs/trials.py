"""An evaluation directory's trials.jsonl: one JSON object per finished trial, appended as it ends."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline import atomic
from pipeline.runs.schemas import EVAL_INFO, EvalInfo, SchemaError, TrialLine, validate
from pipeline.seeds import job_seed
from planner.errors import UserError
from planner.schema import read_json_file

TRIALS = "trials.jsonl"
EVAL_INFO_FIX = "evaluate again into a new --out with this version of `pipe eval`"


def read_eval_info(out: Path, fix: str = EVAL_INFO_FIX) -> dict | None:
    """eval.json checked against EvalInfo (this tool's schema version among it); None when absent."""
    path = Path(out) / EVAL_INFO
    if not path.exists():
        return None
    info = read_json_file(path, UserError, fix)
    validate(EvalInfo, info, path, fix)
    return info


def held_out_seed(base_seed: int, task: str, trial: int) -> int:
    """The start every method of an evaluation plans from in its trial `trial` of `task`: a seed of
    the eval stream, which collection never draws from."""
    return job_seed(base_seed, "eval", task, trial)


def _not_held_out(trial: dict, tasks: dict) -> str | None:
    """Why a trial is not one eval.json's record of its task made (`tasks`: its EvalInfo tasks), or
    None. Neither methods nor trial counts are recorded: a rerun may ask for fewer or more of them."""
    task, method, i, seed = trial["task"], trial["method"], trial["trial"], trial["seed"]
    if task not in tasks:
        return (f"a {task} trial, but {EVAL_INFO} records no {task} evaluation (its MDEs and settings); "
                f"restore {EVAL_INFO}, or delete that line")
    if i is None:  # every line pipe eval writes has its index
        return (f"the {method} trial of {task} from seed {seed} has no trial index; delete that line to run its "
                f"trial again")
    want = held_out_seed(tasks[task]["seed"], task, i)
    if seed != want:
        return (f"the {method} trial {i} of {task} has seed {seed}, not that trial's held-out seed {want} "
                f"(base seed {tasks[task]['seed']} in {EVAL_INFO}); delete that line to run its trial again")
    return None


def read_trials(out: Path) -> list[dict]:
    """The trials of an evaluation directory. Only a last line without its newline can be cut by a
    crash while appending: it is skipped, and its trial runs again on resume (`drop_cut_line`). Any
    other line that does not parse, breaks the TrialLine schema or records a trial (task, method,
    seed) a line before it holds, is refused: a resume never runs a recorded trial again, so two
    lines of one trial are two files put together, and which one counts is the user's choice. Beside
    an eval.json, so is a line that is not one of the held-out trials it records (`_not_held_out`):
    results would count it as one."""
    path = Path(out) / TRIALS
    info = read_eval_info(out)  # the trials of another version's evaluation are refused with it
    if not path.exists():
        return []
    fix = "delete that line to run its trial again"
    pieces = path.read_bytes().split(b"\n")
    pieces.pop()  # after the last newline: empty, or a line cut while it was appended
    trials = []
    first_line: dict[tuple, int] = {}
    for n, line in enumerate(pieces, 1):
        try:  # a blank line is damage too: appends never write one
            t = json.loads(line.decode("utf-8"))
        except (ValueError, RecursionError):  # not UTF-8, not JSON, an int of > 4300 digits, nested too deep
            raise SchemaError(f"{path} line {n}: not valid JSON; {fix}") from None
        t = validate(TrialLine, t, path, fix, line=n).model_dump()  # as declared, defaults filled in
        problem = None if info is None else _not_held_out(t, info["tasks"])
        if problem:
            raise SchemaError(f"{path} line {n}: {problem}")
        key = (t["task"], t["method"], t["seed"])
        if key in first_line:
            raise SchemaError(f"{path} line {n}: the {key[1]} trial of {key[0]} from seed {key[2]} is already on "
                              f"line {first_line[key]}; delete the line that should not count")
        first_line[key] = n
        trials.append(t)
    return trials


def drop_cut_line(out: Path) -> None:
    """Rewrite trials.jsonl without a last line cut by a crash (before appending to it again, so the
    cut line never ends up between whole ones)."""
    path = Path(out) / TRIALS
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        atomic.write_bytes(path, data[: data.rfind(b"\n") + 1])


def append_trial(out: Path, trial: dict) -> None:
    atomic.append_line(Path(out) / TRIALS, json.dumps(trial))
