"""Transition models on hand-computed cases, the deviation metric, and the simulator model."""

import math

import numpy as np
import pytest
from conftest import make_state

from planner import constants as C
from planner.deviation import deviation
from planner.models.analytical import AnalyticalDrawer, AnalyticalPickPlace
from planner.state import State
from planner.tasks import Task

DRAWER_CLOSED = (0.40, C.DRAWER_FRONT_Y_CLOSED, 0.045)


def one(model, skill, state: State, params) -> State:
    return State(model.predict_batch(skill, state.vec[None], np.asarray(params, dtype=float)[None])[0])


def test_deviation_metric():
    a = make_state().vec
    b = a.copy()
    b[0] += 0.03  # ee x by 3 cm
    b[4 + 1] += 0.04  # rod0 y by 4 cm -> half counts
    b[8 + 3] += 1.0  # a yaw change does not count
    b[14] += 0.01  # drawer y by 1 cm
    assert deviation(b, a) == pytest.approx(0.03 + 0.5 * 0.04 + 0.01)
    batch = deviation(np.stack([a, b]), np.stack([a, a]))
    assert batch.shape == (2,) and batch[0] == 0.0


def test_pick_place_free_space_moves_only_the_hand(box_task):
    m = AnalyticalPickPlace(box_task)
    s = make_state(ee=(0.4, 0.0, 0.25, 0.0))
    out = one(m, "pick", s, [0.55, 0.05, 0.0115, 0.3])
    np.testing.assert_allclose(out.ee, [0.55, 0.05, 0.0115, 0.3])
    np.testing.assert_array_equal(out.rod(0), s.rod(0))
    np.testing.assert_array_equal(out.rod(1), s.rod(1))
    assert out.gripper_width == pytest.approx(C.ROD_WIDTH)


def test_pick_place_carries_the_rod_and_drops_it_to_the_floor(box_task):
    m = AnalyticalPickPlace(box_task)
    # hand holds rod0 5 cm from its centre (rod along y, hand yaw pi/2 across it)
    s = make_state(ee=(0.5, 0.17, 0.0115, math.pi / 2), rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH)
    out = one(m, "lift-and-drop", s, [0.43, -0.10, 0.18, 0.0])  # turn the hand by -pi/2
    # offset (0, -0.05) turned by -pi/2 -> (-0.05, 0); rod yaw 0 - pi/2 folded to -pi/2
    np.testing.assert_allclose(out.rod(0)[:3], [0.43 - 0.05, -0.10, C.ROD_HEIGHT / 2], atol=1e-12)
    assert out.rod(0)[3] == pytest.approx(-math.pi / 2)
    np.testing.assert_array_equal(out.rod(1), s.rod(1))
    np.testing.assert_allclose(out.ee, [0.43, -0.10, 0.18, 0.0])
    assert out.gripper_width == pytest.approx(C.GRIPPER_OPEN_WIDTH)


def test_pick_place_drops_onto_the_open_drawer_bottom_and_the_chest(drawer_task):
    m = AnalyticalPickPlace(drawer_task)
    front = (0.40, -0.04, 0.045)
    s = make_state(ee=(0.4, -0.25, 0.0115, math.pi / 2), rod0=(0.4, -0.25, 0.0115, 0.0), width=C.ROD_WIDTH,
                   drawer=front)
    over_drawer = one(m, "lift-and-drop", s, [0.40, 0.05, 0.18, math.pi / 2])
    assert over_drawer.rod(0)[2] == pytest.approx(C.DRAWER_FLOOR_Z + C.ROD_HEIGHT / 2)
    over_chest = one(m, "lift-and-drop", s, [0.40, 0.30, 0.18, math.pi / 2])
    assert over_chest.rod(0)[2] == pytest.approx(C.CHEST_HEIGHT + C.ROD_HEIGHT / 2)
    on_floor = one(m, "lift-and-drop", s, [0.60, -0.10, 0.18, math.pi / 2])
    assert on_floor.rod(0)[2] == pytest.approx(C.ROD_HEIGHT / 2)
    assert over_drawer.drawer[1] == front[1]  # this model never moves the drawer


def test_drawer_model_contact_moves_the_drawer_by_the_pull(drawer_task):
    m = AnalyticalDrawer(drawer_task)
    s = make_state(drawer=DRAWER_CLOSED, width=0.07)
    y0 = C.DRAWER_FRONT_Y_CLOSED + 0.02
    params = [0.41, y0, C.DRAWER_FLOOR_Z + 0.04, math.pi / 2, y0 - 0.15]
    out = one(m, "open-drawer", s, params)
    assert out.drawer[1] == pytest.approx(C.DRAWER_FRONT_Y_CLOSED - 0.15)
    np.testing.assert_allclose(out.ee[:3], [0.41, y0 - 0.15, C.DRAWER_FLOOR_Z + 0.04])


@pytest.mark.parametrize("change", [
    {"x": 0.70},  # beside the drawer
    {"y": C.DRAWER_FRONT_Y_CLOSED - 0.05},  # in front of the front: pulling moves nothing
    {"y": C.DRAWER_FRONT_Y_CLOSED + 0.10},  # deep inside, far behind the front
    {"z": 0.20},  # above the front
])
def test_drawer_model_no_contact_no_motion(drawer_task, change):
    m = AnalyticalDrawer(drawer_task)
    s = make_state(drawer=DRAWER_CLOSED, width=0.07)
    p = {"x": 0.41, "y": C.DRAWER_FRONT_Y_CLOSED + 0.02, "z": C.DRAWER_FLOOR_Z + 0.04}
    p.update(change)
    out = one(m, "open-drawer", s, [p["x"], p["y"], p["z"], math.pi / 2, p["y"] - 0.15])
    assert out.drawer[1] == pytest.approx(C.DRAWER_FRONT_Y_CLOSED)


def test_drawer_model_is_free_space_for_pick_and_place(drawer_task):
    m = AnalyticalDrawer(drawer_task)
    s = make_state(ee=(0.5, 0.17, 0.0115, math.pi / 2), rod0=(0.5, 0.12, 0.0115, 0.0), width=C.ROD_WIDTH,
                   drawer=DRAWER_CLOSED)
    out = one(m, "lift-and-drop", s, [0.43, -0.10, 0.18, 0.0])
    np.testing.assert_array_equal(out.rod(0), s.rod(0))


def test_batched_prediction_equals_row_by_row(drawer_task):
    rng = np.random.default_rng(0)
    states = np.stack([make_state(ee=(0.4 + 0.1 * rng.random(), 0.0, 0.05, 0.0), width=C.ROD_WIDTH,
                                  drawer=DRAWER_CLOSED).vec for _ in range(16)])
    params = np.column_stack([rng.uniform(0.3, 0.6, 16), rng.uniform(-0.2, 0.1, 16), np.full(16, 0.18),
                              rng.uniform(-1, 1, 16)])
    for m in (AnalyticalPickPlace(drawer_task), AnalyticalDrawer(drawer_task)):
        batch = m.predict_batch("lift-and-drop", states, params)
        rows = np.stack([m.predict_batch("lift-and-drop", s[None], a[None])[0] for s, a in zip(states, params)])
        np.testing.assert_array_equal(batch, rows)


@pytest.fixture(scope="module")
def sim_box():
    from planner.models.simulator import SimulatorModel

    m = SimulatorModel(Task("rod-in-box"))
    yield m
    m.close()


def test_simulator_is_deterministic(sim_box):
    s = make_state(rod0=(0.5, 0.12, 0.0115, 0.0))
    a = np.array([0.5, 0.12, 0.0115, math.pi / 2])
    first = sim_box.predict_batch("pick", s.vec[None], a[None])[0]
    sim_box.predict_batch("pick", make_state().vec[None], np.array([[0.3, 0.1, 0.05, 0.0]]))  # something else between
    second = sim_box.predict_batch("pick", s.vec[None], a[None])[0]
    np.testing.assert_array_equal(first, second)


def test_simulator_agrees_with_world_on_a_free_space_move(sim_box):
    from planner.world.world import PybulletWorld

    task = Task("rod-in-box")
    with PybulletWorld(record=False) as world:
        obs = world.reset(task, 4)
        # a "pick" far from both rods is a free-space move of the hand
        a = np.array([0.30, -0.25, 0.10, 0.2])
        pred = sim_box.predict_batch("pick", obs.vec[None], a[None])[0]
        _, info = world.execute("pick", a)
    true = info.true_state.vec
    assert np.linalg.norm(pred[:3] - true[:3]) < 0.02
    np.testing.assert_allclose(pred[4:7], true[4:7], atol=0.01)  # rods untouched in both


def test_simulator_picks_and_carries_a_rod(sim_box):
    s = make_state(rod0=(0.5, 0.12, 0.0115, 0.0))
    picked = sim_box.predict_batch("pick", s.vec[None], np.array([[0.5, 0.12, 0.0115, math.pi / 2]]))[0]
    assert picked[12] == pytest.approx(C.ROD_WIDTH, abs=0.004)  # closed on the rod
    dropped = sim_box.predict_batch("lift-and-drop", picked[None], np.array([[0.43, -0.127, 0.18, 0.0]]))[0]
    assert Task("rod-in-box").is_goal(State(dropped))
