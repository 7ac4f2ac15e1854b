"""The simulator model: a pybullet rollout of the same skill controller with the model's physics profile.

One DIRECT client per model, kept for its life; each prediction empties it (resetSimulation), builds
the scene again without visual shapes, sets it to the observed state and runs the skill. A prediction
is thus a function of the state and the parameters alone. A saved state restored into a used scene
was not: pybullet keeps state across restoreState that no getter shows, and where a rollout is
chaotic (a rod landing on an edge) it followed the rollouts before, so plans depended on how
predictions were spread over processes. The rebuild costs 15-30 ms of CPU, about 10 % of a prediction (docs/performance.md).
"""

from __future__ import annotations

import numpy as np

from planner.skills import holding
from planner.state import State
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.profile import PhysicsProfile, model_profile
from planner.world.scene import Scene, populate_scene
from planner.world.sync import read_state, write_state

SETTLE_S = 0.05  # let contacts of the set-up state settle before the skill starts


class SimulatorModel:
    name = "simulator"

    controller_class: type[Controller] = Controller  # the skill controller each rollout runs

    def __init__(self, task: Task, profile: PhysicsProfile | None = None) -> None:
        self.task = task
        self.profile = profile or model_profile(task.name)
        self.client: int | None = p.connect(p.DIRECT)
        # the scene and controller of the last rollout; every prediction builds its own (fresh_scene)
        self.scene: Scene | None = None
        self.ctl: Controller | None = None
        self.last_terminated: list[bool] = []

    def close(self) -> None:
        if self.client is not None:
            p.disconnect(physicsClientId=self.client)
            self.client = self.scene = self.ctl = None

    def __del__(self) -> None:  # a model is often dropped without close(); free its client
        try:
            self.close()
        except Exception:
            pass

    def fresh_scene(self) -> None:
        """The empty scene, built anew in the model's client with a new controller (its step count
        starts at 0): nothing of an earlier rollout is left."""
        p.resetSimulation(physicsClientId=self.client)
        self.scene = populate_scene(self.client, self.task.name, self.profile)
        self.ctl = self.controller_class(self.scene, self.profile)

    def predict(self, skill: str, state: State, params: np.ndarray) -> tuple[State, bool]:
        """The state after the skill, and whether the skill terminated in the rollout."""
        self.fresh_scene()
        write_state(self.scene, self.ctl, state, holding(state))
        self.ctl.step(max(1, round(SETTLE_S / self.profile.time_step)))
        res = self.ctl.execute(skill, np.asarray(params, dtype=np.float64))
        return read_state(self.scene, self.ctl), res.terminated

    def predict_batch(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(states)
        params = np.atleast_2d(params)
        out = np.empty_like(states, dtype=np.float64)
        self.last_terminated = []
        for i, (s, a) in enumerate(zip(states, params)):
            nxt, term = self.predict(skill, State(s), a)
            out[i] = nxt.vec
            self.last_terminated.append(term)
        return out
