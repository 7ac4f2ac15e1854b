"""Logging an evaluation's trials: planner statistics per trial and, when recorded, the search trees.

Entities:
  search/<task>/fixtures                                    the task's box or chest, for context
  search/<task>/<method>/seed_<seed>/queue_<queue>/target_rod|ee
                                                            expanded states (Points3D), coloured by
                                                            their queue (anchor, or a model's queue)
  plots/eval/<task>/<method>/planning_time_s               on the `trial` timeline (order in trials.jsonl)
  plots/eval/<task>/<method>/model_evals/<model>           summed over skills
Trials come checked against pipeline/runs/schemas.py::TrialLine (tree nodes: {queue, state of
16 floats}); a trial without a tree plots its statistics alone.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from pipeline.view import geometry as G
from planner.state import EE, pose_slice
from planner.tasks import Task

TIMELINE = "trial"


def _entity_part(value) -> str:
    """A name usable inside an entity path."""
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(value)) or "_"


def _evals_per_model(evals: dict[str, dict[str, int]]) -> dict[str, int]:
    """Model evaluations per model, summed over skills."""
    out: dict[str, int] = defaultdict(int)
    for per in evals.values():
        for model, n in per.items():
            out[model] += n
    return dict(out)


@dataclass
class SearchLogger:
    rec: rr.RecordingStream
    trees: int = 0
    nodes: int = 0
    tasks_done: set[str] = field(default_factory=set)

    def _fixtures(self, task: str) -> None:
        if task in self.tasks_done:
            return
        self.tasks_done.add(task)
        if task == "rod-in-box":
            half, centre = G.box_parts_world()
            centre = centre + np.array(G.box_origin())
            color = G.BOX_COLOR
        else:
            half, centre = G.chest_parts_world()
            color = G.CHEST_COLOR
        self.rec.log(f"search/{task}/fixtures", rr.Boxes3D(half_sizes=half, centers=centre,
                                                           colors=[(*color, 80)], fill_mode="solid"), static=True)

    def _tree(self, trial: dict, task: str, tree: list) -> None:
        target = pose_slice(f"rod{Task(task).target_rod}")
        groups: dict[str, list[tuple[tuple, np.ndarray]]] = defaultdict(list)
        for node in tree:  # declared in pipeline/runs/schemas.py::TreeNode
            groups[_entity_part(node["queue"])].append((G.queue_color(node["queue"]), np.asarray(node["state"])))
        self._fixtures(task)
        base = f"search/{task}/{_entity_part(trial['method'])}/seed_{trial['seed']}"
        for q, nodes in groups.items():
            states = np.stack([v for _, v in nodes])
            colors = [c for c, _ in nodes]
            self.rec.log(f"{base}/queue_{q}/target_rod", rr.Points3D(states[:, target][:, :3], colors=colors,
                                                                      radii=0.004), static=True)
            self.rec.log(f"{base}/queue_{q}/ee", rr.Points3D(states[:, EE][:, :3], colors=colors, radii=0.003),
                         static=True)
            self.nodes += len(nodes)
        self.trees += 1

    def log_trial(self, k: int, trial: dict) -> None:
        task, method = str(trial["task"]), str(trial["method"])
        self.rec.set_time(TIMELINE, sequence=k)
        plots = f"plots/eval/{_entity_part(task)}/{_entity_part(method)}"
        self.rec.log(f"{plots}/planning_time_s", rr.Scalars(trial["planning_time_s"]))
        for model, n in _evals_per_model(trial["model_evals"]).items():
            self.rec.log(f"{plots}/model_evals/{_entity_part(model)}", rr.Scalars(float(n)))
        self.rec.log("log/trials", rr.TextLog(
            f"trial {k}: {task} {method} seed {trial['seed']}: plan found {trial['plan_found']}, "
            f"goal reached {trial['goal_reached']}", level="INFO"))
        if trial["tree"]:
            self._tree(trial, task, trial["tree"])
