"""Logging an evaluation's trials: planner statistics per trial and, when recorded, the search trees.

Entities:
  search/<task>/fixtures                                    the task's box or chest, for context
  search/<task>/<method>/seed_<seed>/queue_<queue>/target_rod|ee
                                                            expanded states (Points3D), coloured by the
                                                            node's model, or by its queue when no model
  plots/eval/<task>/<method>/planning_time_s               on the `trial` timeline (order in trials.jsonl)
  plots/eval/<task>/<method>/model_evals/<model>           summed over skills
Tree nodes are {queue, state (16 floats), optional model}; a trial without a tree, or malformed
nodes, are skipped.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from pipeline.view import geometry as G
from planner.state import EE, STATE_DIM, pose_slice
from planner.tasks import Task

TIMELINE = "trial"


def _entity_part(value) -> str:
    """A name usable inside an entity path."""
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(value)) or "_"


def _evals_per_model(evals) -> dict[str, float]:
    """Model evaluations per model, from {model: n} or {skill: {model: n}} (summed over skills)."""
    out: dict[str, float] = defaultdict(float)
    if isinstance(evals, (int, float)) and not isinstance(evals, bool):
        out["all"] += float(evals)
    elif isinstance(evals, dict):
        for key, value in evals.items():
            if isinstance(value, (int, float)):
                out[str(key)] += float(value)
            elif isinstance(value, dict):
                for model, n in value.items():
                    if isinstance(n, (int, float)):
                        out[str(model)] += float(n)
    return dict(out)


@dataclass
class SearchLogger:
    rec: rr.RecordingStream
    trees: int = 0
    nodes: int = 0
    skipped_nodes: int = 0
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
        try:
            target = pose_slice(f"rod{Task(task).target_rod}")
        except ValueError:
            return  # an unknown task name; its statistics are still plotted
        groups: dict[str, list[tuple[tuple, np.ndarray]]] = defaultdict(list)
        for node in tree:
            state = node.get("state") if isinstance(node, dict) else None
            v = np.asarray(state, dtype=np.float64) if isinstance(state, list) else None
            if v is None or v.shape != (STATE_DIM,) or not np.all(np.isfinite(v)):
                self.skipped_nodes += 1
                continue
            queue = str(node.get("queue", "queue"))
            groups[_entity_part(queue)].append((G.queue_color(queue, node.get("model")), v))
        if not groups:
            return
        self._fixtures(task)
        base = f"search/{task}/{_entity_part(trial['method'])}/seed_{_entity_part(trial.get('seed', 'na'))}"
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
        if isinstance(trial.get("planning_time_s"), (int, float)):
            self.rec.log(f"{plots}/planning_time_s", rr.Scalars(float(trial["planning_time_s"])))
        for model, n in _evals_per_model(trial.get("model_evals")).items():
            self.rec.log(f"{plots}/model_evals/{_entity_part(model)}", rr.Scalars(n))
        self.rec.log("log/trials", rr.TextLog(
            f"trial {k}: {task} {method} seed {trial.get('seed')}: plan found {trial.get('plan_found')}, "
            f"goal reached {trial.get('goal_reached')}", level="INFO"))
        tree = trial.get("tree")
        if isinstance(tree, list) and tree:
            self._tree(trial, task, tree)
