"""Logging one episode into a rerun recording at a time offset (episodes of a run lie end to end).

Entities (all on the `sim_time` timeline):
  world/panda/<link>, world/rod0|rod1, world/drawer, world/ee, world/tf/<other>  poses from /tf
  world/fixtures/box|chest                      the task's fixed geometry
  world/observed/...                            the observed (noisy) state at each skill's start and end
  world/predicted/<model>/rod0|rod1|drawer|ee   each model's predicted state after the skill (ghosts),
                                                from the skill's start until the next skill starts
  plots/deviation/<model>                       deviation per executed skill
  plots/mde/<model>/predicted|true|dmax         with --mdes: the MDE's estimate against the truth
  log                                           episode and skill summaries
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from pipeline.runs.format import Episode
from pipeline.view import geometry as G
from planner import constants as C
from planner.records import Frame, Transition
from planner.state import DRAWER, OBJECTS, pose_slice
from planner.world.scene import drawer_front_closed

TIMELINE = "sim_time"
FIXED_FRAMES = {"box": "world/fixtures/box", "chest": "world/fixtures/chest"}
OBJECT_FRAMES = {"rod0": "world/rod0", "rod1": "world/rod1", "drawer": "world/drawer", "ee": "world/ee"}
EE_AXIS_LENGTH = 0.06


@dataclass
class MdeLookup:
    """Learned MDEs per task, loaded on first use (planner.mde.MDESet)."""

    root: Path
    sets: dict[str, Any] = field(default_factory=dict)

    def get(self, task: str):
        if task not in self.sets:
            from planner.mde import MDESet

            self.sets[task] = MDESet.load(self.root, task, complete=False)  # a viewer shows what there is
        return self.sets[task]


@dataclass
class EpisodeLogger:
    """Logs episodes into one recording; remembers what static data it has already sent."""

    rec: rr.RecordingStream
    mdes: MdeLookup | None = None
    static_done: set[str] = field(default_factory=set)
    series_done: set[str] = field(default_factory=set)
    last_task: str | None = None

    # ------------------------------------------------------------------ static data
    def _static(self, entity: str, archetype: Any, *more: Any) -> None:
        if entity not in self.static_done:
            self.rec.log(entity, archetype, *more, static=True)
            self.static_done.add(entity)

    def _series_style(self, entity: str, name: str, color) -> None:
        if entity not in self.series_done:
            self.rec.log(entity, rr.SeriesLines(names=name, colors=[color], widths=2.0), static=True)
            self.series_done.add(entity)

    def _frame_geometry(self, name: str, entity: str) -> None:
        """Static shapes under a /tf frame's entity (the drawer's come with the task's fixtures)."""
        meshes = G.panda_meshes_cached()
        if name in meshes:
            path, rotation = meshes[name]
            mesh = rr.Asset3D(path=path, albedo_factor=(*G.ROBOT_COLOR, 255))
            if rotation is None:
                self._static(f"{entity}/mesh", mesh)
            else:
                self._static(f"{entity}/mesh", mesh, rr.Transform3D(quaternion=rotation))
        elif name in ("rod0", "rod1"):
            i = int(name[-1])
            self._static(f"{entity}/box", rr.Boxes3D(half_sizes=[C.ROD_HALF_EXTENTS], colors=[G.ROD_COLORS[i]],
                                                     fill_mode="solid", labels=[name]))
        elif name == "ee" or entity.startswith("world/tf/"):
            self._static(f"{entity}/axes", rr.TransformAxes3D(EE_AXIS_LENGTH))

    # ------------------------------------------------------------------ per episode
    def _fixtures(self, task: str, t0: float) -> None:
        """The box or the chest at the episode's start; cleared first when the task changes."""
        if task == self.last_task:
            return
        self.rec.set_time(TIMELINE, duration=t0)
        if self.last_task is not None:
            self.rec.log("world/fixtures", rr.Clear(recursive=True))
            self.rec.log("world/drawer", rr.Clear(recursive=True))
        if task == "rod-in-box":
            half, centre = G.box_parts_world()
            self.rec.log("world/fixtures/box", rr.Transform3D(translation=G.box_origin(), quaternion=[0, 0, 0, 1]))
            self.rec.log("world/fixtures/box/walls", rr.Boxes3D(half_sizes=half, centers=centre,
                                                                colors=[G.BOX_COLOR], fill_mode="solid"))
        else:
            half, centre = G.chest_parts_world()
            self.rec.log("world/fixtures/chest/walls", rr.Boxes3D(half_sizes=half, centers=centre,
                                                                  colors=[(*G.CHEST_COLOR, 160)], fill_mode="solid"))
            # the drawer's start pose until /tf moves it (imported episodes may not publish it)
            self.rec.log("world/drawer", rr.Transform3D(translation=drawer_front_closed(), quaternion=[0, 0, 0, 1]))
            half, centre = G.drawer_parts_local()
            self.rec.log("world/drawer/parts", rr.Boxes3D(half_sizes=half, centers=centre,
                                                          colors=[G.DRAWER_COLOR], fill_mode="solid"))
        self.last_task = task

    def _frames(self, frames: list[Frame], t0: float) -> None:
        """/tf poses as one column per frame name (fast: one call per entity, not per sample)."""
        by_name: dict[str, list[tuple[float, tuple, tuple]]] = defaultdict(list)
        for f in frames:
            for name, (p, q) in f.poses.items():
                by_name[name].append((t0 + f.t, p, q))
        for name, samples in by_name.items():
            entity = OBJECT_FRAMES.get(name) or FIXED_FRAMES.get(name)
            if entity is None:
                entity = f"world/panda/{name}" if name in G.panda_meshes_cached() else f"world/tf/{name}"
            self._frame_geometry(name, entity)
            times = np.array([s[0] for s in samples])
            self.rec.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                columns=rr.Transform3D.columns(translation=np.array([s[1] for s in samples]),
                                               quaternion=np.array([s[2] for s in samples])),
            )

    def _state_boxes(self, entity: str, state: np.ndarray, task: str, color, fill: str) -> None:
        """Rods, drawer and hand of a state vector, as boxes and a point."""
        for i in (0, 1):
            x, y, z, yaw = state[pose_slice(f"rod{i}")]
            self.rec.log(f"{entity}/rod{i}", rr.Boxes3D(centers=[[x, y, z]], half_sizes=[C.ROD_HALF_EXTENTS],
                                                       quaternions=[G.yaw_quat(yaw)], colors=[color], fill_mode=fill))
        if task == "rod-in-drawer":
            half, centre = G.drawer_parts_local()
            self.rec.log(f"{entity}/drawer", rr.Boxes3D(half_sizes=half, centers=centre + state[DRAWER],
                                                       colors=[color], fill_mode=fill))
        self.rec.log(f"{entity}/ee", rr.Points3D([state[pose_slice(OBJECTS[0])][:3]], colors=[color], radii=0.008))

    def _transition(self, tr: Transition, task: str, t0: float) -> None:
        # The ghosts appear when the skill starts (what each model expects) and stay until the next
        # skill starts, so at the skill's end they stand beside what was observed.
        self.rec.set_time(TIMELINE, duration=t0 + tr.t_start)
        self.rec.log("world/predicted", rr.Clear(recursive=True))
        self._state_boxes("world/observed", tr.state_before, task, G.OBSERVED_COLOR, "majorwireframe")
        for p in tr.predictions:
            self._state_boxes(f"world/predicted/{p.model}", p.predicted, task,
                              G.model_color(p.model, G.GHOST_ALPHA), "solid")
        self.rec.set_time(TIMELINE, duration=t0 + tr.t_end)
        self._state_boxes("world/observed", tr.state_after, task, G.OBSERVED_COLOR, "majorwireframe")
        for p in tr.predictions:
            entity = f"plots/deviation/{p.model}"
            self._series_style(entity, p.model, G.model_color(p.model))
            self.rec.log(entity, rr.Scalars(p.deviation))
        self._mde_plots(tr, task)
        devs = ", ".join(f"{p.model} {p.deviation:.3f} m" for p in tr.predictions) or "no predictions"
        params = " ".join(f"{x:.3f}" for x in tr.params)
        self.rec.log("log", rr.TextLog(f"{tr.index}: {tr.skill} [{params}] terminated={tr.terminated}; "
                                       f"deviation {devs}", level="INFO"))

    def _mde_plots(self, tr: Transition, task: str) -> None:
        if self.mdes is None:
            return
        mset = self.mdes.get(task)
        for p in tr.predictions:
            est = mset.predict(tr.skill, p.model, tr.state_before[None], tr.params[None])
            if est is None:
                continue  # no MDE for this skill and model
            base = f"plots/mde/{p.model}"
            self._series_style(f"{base}/predicted", f"{p.model} MDE", G.model_color(p.model))
            self._series_style(f"{base}/true", f"{p.model} true", G.model_color(p.model, 140))
            self._series_style(f"{base}/dmax", "dmax", G.DMAX_COLOR)
            dmax = mset.dmax.get((tr.skill, p.model), C.DMAX[task].get(tr.skill, float("nan")))
            self.rec.log(f"{base}/predicted", rr.Scalars(float(est[0])))
            self.rec.log(f"{base}/true", rr.Scalars(p.deviation))
            self.rec.log(f"{base}/dmax", rr.Scalars(float(dmax)))

    def log_episode(self, label: str, ep: Episode, frames: list[Frame], t0: float) -> float:
        """Log one episode starting at t0 on the timeline; returns where it ends."""
        task = str(ep.metadata.get("task"))
        self._fixtures(task, t0)
        self.rec.set_time(TIMELINE, duration=t0)
        self.rec.log("world/predicted", rr.Clear(recursive=True))  # the previous episode's last ghosts
        md = ep.metadata
        self.rec.log("log", rr.TextLog(
            f"{label}: {task}, seed {md.get('seed')}, planner {md.get('planner')}, plan found "
            f"{ep.plan.plan_found}, goal reached {md.get('goal_reached')}, {len(ep.transitions)} skills",
            level="INFO"))
        self._frames(frames, t0)
        for tr in ep.transitions:
            self._transition(tr, task, t0)
        # the later of the last /tf frame and the last skill's end: an imported episode may stop its /tf early
        return t0 + max([f.t for f in frames] + [t.t_end for t in ep.transitions], default=0.0)
