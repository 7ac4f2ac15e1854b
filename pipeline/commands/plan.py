"""`pipe plan`: plan with a method, execute the plan in the world, report plan, statistics and outcome."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.executors import check_sim_workers
from planner.constants import METHODS, TASKS
from planner.domain import PlannerSettings
from planner.errors import UserError
from planner.methods import MethodName, method_spec, needing_mdes
from planner.schema import AtLeastOne, Seed, TaskName, request


def load_preconditions(mdes: Optional[Path], task: str):
    """Learned MDE preconditions from a `pipe train` directory, or None (every precondition true)."""
    if mdes is None:
        return None
    from planner.mde import MDESet

    return MDESet.load(mdes, task)


@request
class PlanRequest:
    """The arguments of `pipe plan`, declared (the MDEs' files are checked by their loader)."""

    task: TaskName
    seed: Seed
    method: MethodName
    planner: PlannerSettings
    mdes: Path | None = None
    sim_workers: AtLeastOne = 1

    def __post_init__(self) -> None:
        check_sim_workers("local", None, self.sim_workers)
        if self.sim_workers > 1 and method_spec(self.method).models == "fastest":  # it would be ignored
            raise UserError(f"--sim-workers {self.sim_workers}: {self.method} plans without the simulator; leave "
                            "--sim-workers out")
        if self.mdes is not None and not method_spec(self.method).use_preconditions:  # they would be ignored
            raise UserError(f"--mdes {self.mdes}: {self.method} plans without learned preconditions; give --mdes "
                            f"with {' or '.join(needing_mdes(METHODS))}")


@app.command("plan", short_help="Plan with one method, execute the plan, report statistics.")
def plan_cmd(
    task: str = typer.Option(..., "--task", help=f"Task: {', '.join(TASKS)}."),
    seed: int = options.seed(..., help="Episode seed (start state, world profile, noise) and planner seed."),
    method: str = typer.Option("ours", "--method", help=f"Planning method: {', '.join(METHODS)}."),
    mdes: Optional[Path] = typer.Option(None, "--mdes", help="Directory written by `pipe train`; without it every "
                                        "model precondition is true."),
    timeout: float = typer.Option(300.0, "--timeout", help="Planning time limit in seconds."),
    max_expansions: int = options.count(10_000, "--max-expansions", help="Limit on node expansions."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
    sim_workers: int = options.sim_workers(1, "Local processes, at most the number of cores."),
) -> None:
    """Plan from the world's start state for the seed, execute the plan in the world and report the plan,
    the planner statistics and whether the goal was reached (on the true state)."""
    from planner.planning import ModelPool, plan_and_execute
    from planner.tasks import Task
    from planner.world.world import PybulletWorld

    req = PlanRequest(task, seed, method, options.overrides(PlannerSettings(), options.TIMEOUT_FLAG, timeout_s=timeout,
                                                            max_expansions=max_expansions), mdes, sim_workers)
    t = Task(req.task)
    pre = load_preconditions(req.mdes, req.task)
    pool = ModelPool(t, req.sim_workers)
    try:
        with PybulletWorld(record=False) as world:
            start = world.reset(t, req.seed)
            outcome = plan_and_execute(world, t, start, req.method, pool, pre, req.planner, req.seed)
    finally:
        pool.close()
    result, execution, stats, goal = outcome.result, outcome.execution, outcome.result.stats, outcome.goal_reached
    out = {
        "task": task, "seed": seed, "method": method, **outcome.to_dict(),
        "executed": [] if execution is None else [
            {"skill": e.step.skill, "terminated": e.info.terminated} for e in execution.steps],
    }
    if as_json:
        print(json.dumps(out))
        return
    console = Console()
    unlearned = " (no --mdes: every precondition true)" if pre is None and method_spec(method).use_preconditions else ""
    tbl = Table(title=f"plan: {task}, seed {seed}, {method}{unlearned}")
    for col in ("#", "skill", "params", "model", "terminated"):
        tbl.add_column(col)
    for i, s in enumerate(result.steps):
        term = "-" if execution is None or i >= len(execution.steps) else ("yes" if execution.steps[i].info.terminated else "NO")
        tbl.add_row(str(i), s.skill, " ".join(f"{x:.3f}" for x in s.params), s.model, term)
    console.print(tbl)
    st = Table(title="planner statistics")
    st.add_column("statistic")
    st.add_column("value")
    st.add_row("stop reason", result.stop_reason)
    st.add_row("planning time (s)", f"{stats.planning_time_s:.2f}")
    st.add_row("expansions", ", ".join(f"{k} {v}" for k, v in stats.expansions.items()))
    for skill, per in stats.model_evals.items():
        st.add_row(f"model evals: {skill}", ", ".join(f"{k} {v}" for k, v in per.items()))
    st.add_row("time in models (s)", ", ".join(f"{k} {v:.2f}" for k, v in stats.time_in_model_s.items()))
    console.print(st)
    console.print(f"plan found: [bold]{'yes' if result.plan_found else 'no'}[/bold]   "
                  f"goal reached: [bold]{'yes' if goal else 'no'}[/bold]")
