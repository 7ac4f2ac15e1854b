"""`pipe world run`: the hand-written reference plan, executed in the world."""

from __future__ import annotations

import json
from typing import Annotated, Optional

import typer
from pydantic import BeforeValidator
from rich.console import Console
from rich.table import Table

from pipeline.commands import options
from pipeline.commands.app import world_app
from planner.constants import TASKS
from planner.schema import NumberText, Seed, SkillName, TaskName, comma_separated, request
from planner.skills import SkillError, check_params


@request
class WorldRunRequest:
    """The arguments of `pipe world run`, declared; a skill's parameters are checked against the
    skill (their count) here, against the start state (workspace, precondition) when it is set up."""

    task: TaskName
    seed: Seed
    skill: SkillName | None = None
    params: Annotated[tuple[NumberText, ...], BeforeValidator(comma_separated)] | None = None

    def __post_init__(self) -> None:
        if (self.skill is None) != (self.params is None):
            raise SkillError("--skill and --params go together")
        if self.skill is not None:
            check_params(self.skill, self.params)


@world_app.command("run", short_help="Execute the reference plan in the world.")
def world_run(
    task: str = typer.Option(..., "--task", help=f"Task to set up: {', '.join(TASKS)}."),
    seed: int = options.seed(..., help="Episode seed: fixes the start state, the physics profile "
                             "and the perception noise."),
    skill: Optional[str] = typer.Option(None, "--skill", help="Execute only this skill (pick, lift-and-drop, "
                                        "open-drawer) from the start state, with --params."),
    params: Optional[str] = typer.Option(None, "--params", help="Comma-separated parameters of --skill, e.g. "
                                         "0.5,0.1,0.0115,1.57 for pick (x, y, z, yaw)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table."),
) -> None:
    """Execute the reference plan (RodInBox: Pick, LiftAndDrop; RodInDrawer: OpenDrawer, Pick,
    LiftAndDrop) with generated parameters and report each skill's outcome and whether the goal was
    reached (judged on the true state). With --skill and --params, execute that one skill instead."""
    from planner.reference_plan import run_reference_plan, run_single_skill
    from planner.tasks import Task
    from planner.world.world import PybulletWorld

    req = WorldRunRequest(task, seed, skill, params)
    t = Task(req.task)
    with PybulletWorld(record=False) as world:
        if req.skill is None:
            run = run_reference_plan(world, t, req.seed)
        else:
            run = run_single_skill(world, t, req.seed, req.skill, req.params)
    skills = [
        {"skill": o.skill, "params": [round(float(x), 6) for x in o.params], "terminated": o.terminated,
         "exec_time_s": round(o.exec_time_s, 4)}
        for o in run.outcomes
    ]
    if as_json:
        print(json.dumps({"task": run.task, "seed": run.seed, "skills": skills, "goal_reached": run.goal_reached}))
        return
    table = Table(title=f"{run.task}, seed {run.seed}")
    for col in ("skill", "params", "terminated", "sim time (s)", "wall time (s)"):
        table.add_column(col)
    for o in run.outcomes:
        table.add_row(o.skill, " ".join(f"{x:.3f}" for x in o.params), "yes" if o.terminated else "NO",
                      f"{o.exec_time_s:.2f}", f"{o.wall_time_s:.2f}")
    console = Console()
    console.print(table)
    console.print(f"goal reached: [bold]{'yes' if run.goal_reached else 'no'}[/bold]")
