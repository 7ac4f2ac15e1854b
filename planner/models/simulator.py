"""The simulator model: a pybullet rollout of the same skill controller with the model's physics profile.

One warm DIRECT client per model, built once without visual shapes; each prediction restores the
saved empty scene, sets it to the observed state and runs the skill. Deterministic for a state,
parameters and the model's earlier predictions, but not for a state and parameters alone: after the
clean reset every body's pose, velocity and joint state is the same bit for bit, yet pybullet keeps
some state no getter shows (collision state, most likely: broadphase pairs and the order of contact
manifolds), and where a rollout is chaotic (a rod landing on an edge) the next one can end elsewhere
(tests/test_sim_pool.py::test_a_simulator_prediction_does_not_depend_on_the_predictions_before, an
expected failure). A fresh model per job keeps collection and evaluation a function of the seed.
"""

from __future__ import annotations

import numpy as np

from planner.skills import holding
from planner.state import State
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.profile import PhysicsProfile, model_profile
from planner.world.scene import build_scene
from planner.world.sync import read_state, write_state

SETTLE_S = 0.05  # let contacts of the set-up state settle before the skill starts


class SimulatorModel:
    name = "simulator"

    def __init__(self, task: Task, profile: PhysicsProfile | None = None) -> None:
        self.task = task
        self.profile = profile or model_profile(task.name)
        self.scene = build_scene(task.name, self.profile)
        self.ctl = Controller(self.scene, self.profile)
        self._base = p.saveState(physicsClientId=self.scene.client)
        self.last_terminated: list[bool] = []

    def close(self) -> None:
        if self.scene is not None:
            p.disconnect(physicsClientId=self.scene.client)
            self.scene = None  # type: ignore[assignment]

    def __del__(self) -> None:  # a model is often dropped without close(); free its client
        try:
            self.close()
        except Exception:
            pass

    def _clean_reset(self) -> None:
        """Back to the saved empty scene with no contact history.

        restoreState alone leaves the previous rollout's contact manifolds (finger-rod, finger-drawer)
        in the broadphase cache, and they warm-start the next rollout differently. Moving every body
        apart and stepping once empties them, so the observable state and the contacts' impulses start
        the same; the pairs and manifolds themselves stay, in an order that depends on the rollouts
        before (see the module docstring).
        """
        cid = self.scene.client
        p.restoreState(stateId=self._base, physicsClientId=cid)
        sc = self.scene
        bodies = [sc.panda, *sc.rods, *(b for b in (sc.box, sc.chest) if b is not None)]
        for k, body in enumerate(bodies):
            p.resetBasePositionAndOrientation(body, [5.0 * (k + 1), 5.0, 2.0], [0, 0, 0, 1], physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
        p.restoreState(stateId=self._base, physicsClientId=cid)
        self.ctl.forget_commands()

    def predict(self, skill: str, state: State, params: np.ndarray) -> tuple[State, bool]:
        """The state after the skill, and whether the skill terminated in the rollout."""
        self._clean_reset()
        self.ctl.t = 0.0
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
