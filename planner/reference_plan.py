"""The hand-written reference plan: each task's skills in order, with generated parameters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import constants as C
from planner.skills import SkillError, check_reach, drop_misalignment, generate, holding, precondition
from planner.state import State
from planner.tasks import Task
from planner.world.world import StepInfo, World


@dataclass
class SkillOutcome:
    skill: str
    params: np.ndarray
    terminated: bool
    exec_time_s: float
    wall_time_s: float
    info: StepInfo


@dataclass
class ReferenceRun:
    task: str
    seed: int
    outcomes: list[SkillOutcome]
    goal_reached: bool  # judged on the true state
    final_true: State


def run_reference_plan(world: World, task: Task, seed: int) -> ReferenceRun:
    """RodInBox: Pick, LiftAndDrop. RodInDrawer: OpenDrawer, Pick, LiftAndDrop.

    Each skill takes the first parameters the generator offers for the observed state, except Pick,
    which takes the centre grasp, and LiftAndDrop, which takes the offered drop that best lays the rod
    along the goal's long side and nearest the goal point (what a person writing the plan by hand
    would do). The run is a pure function of the seed.
    """
    obs = world.reset(task, seed)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
    outcomes: list[SkillOutcome] = []
    info = None
    for skill in task.skills:
        cands = generate(task, skill, obs, rng, n=C.PARAMS_PER_SKILL)
        if not cands:
            break
        chosen = min(cands, key=lambda a: _preference(task, skill, obs, a))
        obs, info = world.execute(skill, chosen)
        outcomes.append(SkillOutcome(skill, chosen, info.terminated, info.exec_time_s, info.wall_time_s, info))
    final = info.true_state if info is not None else obs
    return ReferenceRun(task.name, int(seed), outcomes, bool(world.goal_reached()), final)


def _preference(task: Task, skill: str, obs: State, a: np.ndarray) -> float:
    """Lower is better: the grasp nearest the rod's centre; the drop that lays the rod along the
    goal's long side with its centre nearest the goal point; otherwise the generator's order."""
    if skill == "pick":
        return float(np.linalg.norm(a[:2] - obs.rod(task.target_rod)[:2]))
    if skill == "lift-and-drop":
        held = holding(obs)
        r = obs.rod(held)[:2] - obs.ee[:2] if held is not None else np.zeros(2)
        d = a[3] - obs.ee[3]
        landing = a[:2] + np.array([np.cos(d) * r[0] - np.sin(d) * r[1], np.sin(d) * r[0] + np.cos(d) * r[1]])
        return drop_misalignment(obs, a) * 0.05 + float(np.linalg.norm(landing - task.drop_point(obs)))
    return 0.0


def run_single_skill(world: World, task: Task, seed: int, skill: str, params: tuple[float, ...]) -> ReferenceRun:
    """One skill with user-given parameters (as many as the skill takes) from the seed's start state;
    the skill's precondition (including the workspace) is checked first, so a bad request fails
    before anything moves."""
    obs = world.reset(task, seed)
    if skill not in task.skills:
        raise SkillError(f"{skill} is not a skill of {task.name}; choose one of {', '.join(task.skills)}")
    a = check_reach(skill, params)
    if not precondition(task, skill, obs, a):
        raise SkillError(f"{skill} cannot start from the start state of seed {seed}: its precondition fails")
    nxt, info = world.execute(skill, a)
    outcome = SkillOutcome(skill, a, info.terminated, info.exec_time_s, info.wall_time_s, info)
    return ReferenceRun(task.name, int(seed), [outcome], bool(world.goal_reached()), info.true_state)
