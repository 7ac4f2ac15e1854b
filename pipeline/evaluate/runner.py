"""`pipe eval`: every method on the same held-out seeds, resumable, then results, report and plots."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, field
from pathlib import Path
from typing import ClassVar

from pipeline import atomic
from pipeline.evaluate.plots import plot_model_use, plot_planning_time, plot_success
from pipeline.evaluate.report import report_markdown
from pipeline.evaluate.results import summarise
from pipeline.evaluate.trial import TrialSpec, run_trial
from pipeline.executors import Executor, check_executor, check_sim_workers, hand_over, run_jobs, sim_backend
from pipeline.reporting import SILENT, Reporter
from pipeline.runs.schemas import EVAL_INFO, RESULTS_FILE, TrialCount
from pipeline.runs.settings import first_difference
from pipeline.runs.trials import TRIALS, append_trial, drop_cut_line, held_out_seed, read_eval_info, read_trials
from pipeline.sole_writer import sole_writer
from planner.constants import METHODS, SCHEMA_VERSION
from planner.errors import UserError
from planner.mde import WEIGHTS_FILE, MDESet
from planner.mde_meta import RECORD_FIELDS, MDEMeta
from planner.methods import UniqueMethods, needing_mdes
from planner.planning import PlannerSettings
from planner.schema import AtLeastOne, Seed, Str, TaskName, request


@request  # checked once, with its MDE set: frozen, as a changed field would leave the set behind
class EvalRequest:
    """What `pipe eval` (and a reproduction's eval stage) is asked for, declared: a refusal is one
    line naming the option."""

    task: TaskName
    mdes_dir: Path | None  # needed by the methods that plan with learned preconditions only
    trials: TrialCount
    out: Path
    methods: UniqueMethods = METHODS
    seed: Seed = 0
    workers: AtLeastOne = 1
    executor: Executor = "local"
    ray_address: Str | None = None
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    sim_workers: AtLeastOne = 1  # processes for each plan's simulator predictions: the same trials, faster
    # the task's MDE set, checked once here (wrong task or schema: fail before any trial runs); what
    # eval.json and report.md record of it (None: the baselines alone, without MDEs). Each trial worker
    # loads its own.
    mde_set: MDESet | None = field(init=False, repr=False, compare=False)

    OPTIONS: ClassVar[dict[str, str]] = {"mdes_dir": "--mdes"}

    def __post_init__(self) -> None:
        # what the declared fields cannot say alone: their combinations and the file system
        check_executor(self.executor, self.ray_address, self.workers)
        check_sim_workers(self.executor, self.workers, self.sim_workers)
        if self.out.exists() and not self.out.is_dir():
            raise UserError(f"{self.out} is a file, not an evaluation directory; choose another --out")
        if self.mdes_dir is None and (learned := needing_mdes(self.methods)):
            need = needing_mdes(METHODS)
            alone = [m for m in METHODS if m not in need]
            raise UserError(f"--mdes: {' and '.join(learned)} plan with learned preconditions; give --mdes DIR "
                            f"(written by `pipe train`), or --methods of the baselines alone ({', '.join(alone)})")
        object.__setattr__(self, "mde_set", None if self.mdes_dir is None else MDESet.load(self.mdes_dir, self.task))

    def specs(self) -> list[TrialSpec]:
        return [TrialSpec(self.task, m, i, held_out_seed(self.seed, self.task, i), self.planner,
                          None if self.mdes_dir is None else str(Path(self.mdes_dir).resolve()),
                          sim_workers=self.sim_workers,
                          sim_backend=sim_backend(self.executor))
                for i in range(self.trials) for m in self.methods]


def evaluate(req: EvalRequest, *, progress: Reporter = SILENT) -> dict:
    with sole_writer(req.out):  # one run writes an evaluation directory at a time
        return _evaluate(req, progress)


def _evaluate(req: EvalRequest, progress: Reporter) -> dict:
    out = req.out
    trials = read_trials(out)  # checks every whole line, and against eval.json, before anything is written
    check_identity(out, req, {t["task"] for t in trials})
    drop_cut_line(out)
    settings = mde_settings(req.mde_set)
    done = {(t["task"], t["method"], t["seed"]) for t in trials}
    todo = [s for s in req.specs() if s.key not in done]
    progress.start(f"eval {req.task}", len(todo))
    wins = 0

    def record(_: int, trial: dict) -> None:
        nonlocal wins
        append_trial(out, trial)
        wins += trial["goal_reached"]
        progress.advance(f"{trial['method']}: goal {wins} so far")

    hand_over(run_jobs(run_trial, todo, workers=req.workers, executor=req.executor,
                       ray_address=req.ray_address, sim_workers=req.sim_workers), record)
    return write_outputs(out, {"mdes": None if req.mdes_dir is None else str(req.mdes_dir), "seed": req.seed,
                               **settings})


def mdes_digest(mdes: MDESet) -> str:
    """sha256 over what every pair directory of one task's MDEs (planner.mde.task_mdes_dir) predicts
    with: its weights (by the sha256 its meta.json records, which loading checked against the file for
    every pair the task plans with), and the meta.json fields the planner loads (planner/mde_meta.py;
    not the training's records and timings, which change on every retraining)."""
    pairs = {name: [{k: meta.get(k) for k in MDEMeta.model_fields if k != "weights" and k not in RECORD_FIELDS},
                    meta["weights"]["sha256"].get(WEIGHTS_FILE)]
             for name, meta in sorted(mdes.metas.items())}
    return hashlib.sha256(json.dumps(pairs, sort_keys=True).encode()).hexdigest()


def identity(req: EvalRequest) -> dict:
    return {"seed": req.seed, "planner": asdict(req.planner),
            "mdes_digest": None if req.mde_set is None else mdes_digest(req.mde_set)}


def check_identity(out: Path, req: EvalRequest, tasks_with_trials: set[str]) -> None:
    """Refuse to resume a task's trials made with other MDEs or settings, or trials whose MDEs and
    settings are unknown (read_trials has refused those of a task eval.json does not record); record
    the identity (in eval.json, before the first trial) when the task has no trials yet."""
    path = out / EVAL_INFO
    found = read_eval_info(out, f"choose another --out, or delete {path} and {out / TRIALS} to start afresh")
    if found is None and tasks_with_trials:  # recording this run's identity would claim them as its own
        raise UserError(f"{out / TRIALS} holds trials without the {EVAL_INFO} that says which MDEs and settings "
                        f"made them; restore {path}, or move {out / TRIALS} aside to start afresh")
    info = found or {"schema_version": SCHEMA_VERSION, "tasks": {}}
    want = identity(req)
    have = info["tasks"].get(req.task)
    if req.task in tasks_with_trials and (what := first_difference(have, want)) is not None:
        made = _other_mdes(have[what], want[what]) if what == "mdes_digest" else {
            "planner": "with other planner settings than this run's",
            "seed": "with another --seed than this run's"}[what]
        raise UserError(f"{out} holds {req.task} trials made {made}; choose another --out "
                        f"(or delete {out / TRIALS} to start afresh)")
    if have != want:
        atomic.write_json(path, {**info, "tasks": {**info["tasks"], req.task: want}})


def _other_mdes(have: str | None, want: str | None) -> str:
    """How the MDEs of recorded trials differ from a run's: other ones, or MDEs on one side only."""
    if have is None:
        return "without MDEs (the baselines alone), where this run gives --mdes"
    return "with MDEs, where this run gives no --mdes" if want is None else "with other MDEs than this run's"


def mde_settings(mdes: MDESet | None) -> dict:
    """The deviation measure and dmax rule a task's MDEs were trained with, and each pair's test
    metrics, for report.md: from their meta.json (planner/mde_meta.py); none without MDEs."""
    trained = [] if mdes is None else [m for m in mdes.metas.values() if m.get("hyperparameters") is not None]
    if not trained:
        return {}
    hp = trained[0]["hyperparameters"]
    return {"deviation": trained[0].get("deviation") or "paper", "dmax": hp.get("dmax", "paper"),
            "dmax_precision": hp.get("dmax_precision"),
            "mde_metrics": {name: m["metrics"] for name, m in mdes.metas.items() if m.get("metrics")}}


def write_outputs(out: Path, meta: dict) -> dict:
    """results.json, report.md and plots from every trial in the directory."""
    trials = read_trials(out)
    results = summarise(trials)
    atomic.write_json(out / RESULTS_FILE, results)
    atomic.write_bytes(out / "report.md", report_markdown(results, meta).encode())
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    plot_success(results, plots / "success.png")
    plot_planning_time(trials, results, plots / "planning_time.png")
    plot_model_use(results, plots / "model_use.png")
    return results
