"""What kind of directory a path already is, told by the files each stage writes at its top, so that
an --out of one stage never writes into another stage's directory (trials into a run, episodes into
an evaluation), and a stage given the wrong directory to read says which one it is, or where under it
the right ones are."""

from __future__ import annotations

from pathlib import Path

from pipeline.runs.manifest import MANIFEST, RunError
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
PLURALS = {"run": "runs", "dataset": "datasets", "MDE": "MDE directories", "evaluation": "evaluations"}
# what to do with a directory given to a stage that reads another kind
READ_BY = {"run": "`pipe inspect`, `doctor`, `view`, `augment` and `export-bag` read it",
           "dataset": "`pipe train` reads it", "MDE": "give it as --mdes to `pipe eval`, `plan` or `collect`",
           "evaluation": "`pipe compare` and `pipe view` read it, and its report.md sums it up"}
# where a reproduction keeps its stages' directories: OUT/runs/<task>, OUT/data, OUT/mdes, OUT/eval, and
# collection in rounds the same under OUT/ROUND_k/
_WITHIN = ("*", "*/*", "*/*/*")


def is_kind(path: Path, kind: str) -> bool:
    """Whether `path` is a directory with one of the files `kind`'s stage writes at its top."""
    return path.is_dir() and any((path / name).exists() for name in MARKERS[kind])


def other_kind(path: Path, kind: str) -> tuple[str, str] | None:
    """(kind, marker) of the first other stage's file at the top of `path`, or None."""
    for other, names in MARKERS.items():
        if other != kind:
            for name in names:
                if (Path(path) / name).exists():
                    return other, name
    return None


# what `pipe reproduce` and `pipe learning-curve` write: the stages' directories under it, none at its top
REPRODUCTION = "reproduction"


def out_refusal(path: Path, kind: str) -> str | None:
    """Why the existing directory `path` cannot be `kind`'s --out, or None: it is another stage's
    directory, or, for a reproduction, holds runs at its top (a reproduction keeps them in runs/<task>)."""
    found = other_kind(path, kind)
    wanted = "a reproduction's output" if kind == REPRODUCTION else f"{NAMES[kind]} one"
    if found is not None:
        return f"{path} is {NAMES[found[0]]} directory ({found[1]}), not {wanted}; choose another --out"
    if kind == REPRODUCTION:
        run = next((child for child in sorted(path.iterdir()) if is_kind(child, "run")), None)
        if run is not None:
            return (f"{path} holds run directories ({run.name}/), not {wanted}, which keeps its runs in "
                    f"runs/<task>/; choose another --out")
    return None


def pointer(path: Path, kind: str) -> str:
    """The end of a refusal of `path` given as `kind`'s directory: where under it `kind`'s directories
    are (a reproduction's output; the first four), else which other stage's directory it is, else ""."""
    found = sorted({p for pattern in _WITHIN for p in Path(path).glob(pattern) if is_kind(p, kind)})[:4]
    if found:
        return f"; its {PLURALS[kind]}: {', '.join(map(str, found))}"
    other = other_kind(path, kind)
    return f"; it is {NAMES[other[0]]} directory ({other[1]}), not {NAMES[kind]}: {READ_BY[other[0]]}" if other else ""


def require_run_dir(path: Path) -> Path:
    """`path` when it is a run directory (what `pipe collect --out` or `pipe import-bag --out` wrote);
    otherwise one line saying what it is: missing, a file, a reproduction's output (its runs listed) or
    another stage's directory. The door of every command that reads a run."""
    path = Path(path)
    if not path.exists():
        raise RunError(f"{path} does not exist; give a run directory written by `pipe collect --out`")
    if not path.is_dir():
        raise RunError(f"{path} is a file, not a run directory; give the directory of `pipe collect --out`")
    if not is_kind(path, "run"):
        raise RunError(f"{path} is not a run directory (no {RUN_INFO}, {MANIFEST} or {EPISODES}/){pointer(path, 'run')}")
    return path
