"""One evaluation trial: a held-out start, one planning method, the plan executed in the world."""

from __future__ import annotations

import time
from dataclasses import dataclass

from pipeline.collect.episode import load_mdes, model_pool, predict_all
from planner.deviation import contact_mismatches, wrong
from planner.methods import method_spec
from planner.planning import PlannerSettings, plan_and_execute
from planner.tasks import Task
from planner.world.world import PybulletWorld


@dataclass(frozen=True)
class TrialSpec:
    task: str
    method: str
    trial: int
    seed: int
    planner: PlannerSettings
    mdes_dir: str | None
    record_tree: bool = True
    sim_workers: int = 1  # workers for the simulator's predictions (planner.models.sim_pool)
    sim_backend: str = "process"  # where they run: "process", or "ray" (actors) when the job runs on Ray

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.task, self.method, self.seed)


def judge_steps(pool, task: Task, execution) -> list[dict]:
    """Every executed step: the model it was planned with, and for every model of the task whether
    its prediction from the observed state before the step missed what was observed after it
    (planner.deviation.wrong), with its paper deviation and contact mismatches."""
    out = []
    for e in execution.steps:
        after = e.after.vec
        verdict = {
            p.model: {
                "wrong": bool(wrong(p.predicted, after, task.name, e.step.skill)),
                "deviation": round(float(p.deviation), 5),
                "contact_mismatches": int(contact_mismatches(p.predicted, after, task.name)),
            }
            for p in predict_all(pool, task, e.step.skill, e.before, e.step.params, e.after)
        }
        out.append({"skill": e.step.skill, "model": e.step.model, "terminated": e.info.terminated,
                    "models": verdict})
    return out


def run_trial(spec: TrialSpec) -> dict:
    """Plan, execute, and report: one line of trials.jsonl."""
    with model_pool(spec.task, spec.sim_workers, spec.sim_backend) as pool:
        return _run_trial(spec, pool)


def _run_trial(spec: TrialSpec, pool) -> dict:
    task = Task(spec.task)
    pre = load_mdes(spec.mdes_dir, spec.task) if method_spec(spec.method).use_preconditions else None
    tree: list[dict] = []

    def on_expand(queue: str, state) -> None:
        if spec.record_tree:
            tree.append({"queue": queue, "state": [round(float(x), 5) for x in state]})

    t0 = time.perf_counter()
    with PybulletWorld(record=False) as world:
        start = world.reset(task, spec.seed)
        outcome = plan_and_execute(world, task, start, spec.method, pool, pre, spec.planner, spec.seed,
                                   on_expand=on_expand)
        judged = judge_steps(pool, task, outcome.execution) if outcome.execution is not None else []
    return {
        "task": spec.task, "method": spec.method, "trial": spec.trial, "seed": spec.seed,
        **outcome.to_dict(),
        "executed": judged,
        "wall_time_s": time.perf_counter() - t0,
        "tree": tree,
    }
