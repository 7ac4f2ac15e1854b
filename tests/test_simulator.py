"""The simulator model's rollout: a fresh scene and controller for every prediction, the set-up state
left to settle for SETTLE_S before the skill, each row's termination kept, and its client freed.
What it predicts is tested in tests/test_models.py (against the world, and picking a rod)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_state

from planner.models.simulator import SETTLE_S, SimulatorModel
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.profile import model_profile

REACH = np.array([0.30, -0.25, 0.10, 0.2])  # a pick far from both rods: a free-space move of the hand
OUT_OF_REACH = np.array([1.40, 0.00, 0.10, 0.0])


class Counting(Controller):
    """Keeps the physics steps it is asked for, in order."""

    def __init__(self, scene, profile) -> None:
        super().__init__(scene, profile)
        self.steps: list[int] = []

    def step(self, n: int) -> None:
        self.steps.append(n)
        super().step(n)


@pytest.fixture(scope="module")
def sim():
    m = SimulatorModel(Task("rod-in-box"))
    m.controller_class = Counting
    yield m
    m.close()


def test_the_model_runs_the_tasks_model_profile_unless_given_one():
    box, drawer = SimulatorModel(Task("rod-in-box")), SimulatorModel(Task("rod-in-drawer"))
    own = model_profile("rod-in-drawer")
    given = SimulatorModel(Task("rod-in-box"), own)
    try:
        assert box.profile == model_profile("rod-in-box") and drawer.profile == model_profile("rod-in-drawer")
        assert given.profile is own and box.profile != drawer.profile
    finally:
        for m in (box, drawer, given):
            m.close()


@pytest.mark.parametrize("task, settle", [("rod-in-box", 20), ("rod-in-drawer", 10)])
def test_the_set_up_state_settles_for_fifty_milliseconds_before_the_skill(task, settle):
    m = SimulatorModel(Task(task))
    m.controller_class = Counting
    try:
        m.predict("pick", make_state(), REACH)
        assert m.ctl.steps[0] == settle == round(SETTLE_S / m.profile.time_step)
        assert set(m.ctl.steps[1:]) == {m.ctl.steps_per_tick}  # then the skill, tick by tick
    finally:
        m.close()


def test_every_prediction_starts_in_a_fresh_scene_with_a_fresh_controller(sim):
    sim.predict("pick", make_state(), REACH)
    first, first_steps = sim.ctl, sim.ctl.total_steps
    sim.predict("pick", make_state(), REACH)
    assert sim.ctl is not first and sim.ctl.total_steps == first_steps == sum(sim.ctl.steps)
    assert sim.ctl.t == pytest.approx(first_steps * sim.profile.time_step)
    # the table, the Panda, two rods and the box: no body of the rollout before is left
    assert p.getNumBodies(physicsClientId=sim.client) == 5 and sim.scene.rods == (2, 3) and sim.scene.box == 4


def test_each_rows_termination_is_kept_for_the_last_batch_only(sim):
    states = np.stack([make_state().vec] * 2)
    out = sim.predict_batch("pick", states, np.stack([REACH, OUT_OF_REACH]))
    assert out.shape == states.shape and out.dtype == np.float64
    assert sim.last_terminated == [True, False]
    one = sim.predict_batch("pick", make_state().vec, REACH)  # a single row, unbatched
    assert one.shape == (1, states.shape[1]) and sim.last_terminated == [True]
    np.testing.assert_array_equal(one[0], out[0])


def test_a_prediction_returns_the_state_read_back_and_whether_the_skill_terminated(sim):
    nxt, term = sim.predict("pick", make_state(), OUT_OF_REACH)
    assert term is False and nxt.ee[0] < 1.0  # the hand stopped at the arm's reach
    nxt, term = sim.predict("pick", make_state(), REACH)
    assert term is True and np.linalg.norm(nxt.ee[:3] - REACH[:3]) < 0.01


def test_close_frees_the_client_once():
    m = SimulatorModel(Task("rod-in-box"))
    m.predict("pick", make_state(), REACH)
    client = m.client
    m.close()
    assert m.client is None and m.scene is None and m.ctl is None
    assert not p.isConnected(physicsClientId=client)
    m.close()  # a second close, and the model dropped after it, are no-ops
    del m
