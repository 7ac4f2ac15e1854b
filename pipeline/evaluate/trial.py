"""One evaluation trial: a held-out start, one planning method, the plan executed in the world."""

from __future__ import annotations

import time
from dataclasses import dataclass

from pipeline.collect.episode import load_mdes, model_pool, predict_all
from planner.deviation import contact_mismatches, wrong
from planner.planning import PlannerSettings, execute_plan, plan_from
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
    task = Task(spec.task)
    pool = model_pool(spec.task)
    pre = load_mdes(spec.mdes_dir, spec.task) if spec.method in ("ours", "one-queue") else None
    tree: list[dict] = []

    def on_expand(queue: str, state) -> None:
        if spec.record_tree:
            tree.append({"queue": queue, "state": [round(float(x), 5) for x in state]})

    t0 = time.perf_counter()
    with PybulletWorld(record=False) as world:
        start = world.reset(task, spec.seed)
        result = plan_from(task, start, spec.method, pool, pre, spec.planner, spec.seed, on_expand=on_expand)
        execution = execute_plan(world, task, start, result.steps) if result.plan_found else None
        judged = judge_steps(pool, task, execution) if execution is not None else []
    st = result.stats
    return {
        "task": spec.task, "method": spec.method, "trial": spec.trial, "seed": spec.seed,
        "plan_found": result.plan_found,
        "goal_reached": bool(execution and execution.goal_reached),
        "stop_reason": result.stop_reason,
        "planning_time_s": st.planning_time_s,
        "expansions": st.expansions,
        "model_evals": st.model_evals,
        "time_in_model_s": st.time_in_model_s,
        "plan": [{"skill": s.skill, "model": s.model, "params": [float(x) for x in s.params]} for s in result.steps],
        "executed": judged,
        "aborted_at": None if execution is None else execution.aborted_at,
        "wall_time_s": time.perf_counter() - t0,
        "tree": tree,
    }
