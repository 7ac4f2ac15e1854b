"""Transition models on hand-computed cases, the deviation metric, and the simulator model."""

import math

import numpy as np
import pytest
from conftest import make_state, rotation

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


def test_pick_place_keeps_the_rod_fixed_in_the_hand_at_any_turn(box_task):
    m = AnalyticalPickPlace(box_task)
    hand_yaw, goal_yaw, rod_yaw = 0.4, 1.1, 1.2  # the hand turns by 0.7: the rod to 1.9, seen as 1.9 - pi
    ee, rod = np.array([0.45, 0.05]), np.array([0.47, 0.11])  # held 6.3 cm from its centre, off both axes
    s = make_state(ee=(*ee, 0.0115, hand_yaw), rod0=(*rod, 0.0115, rod_yaw), width=C.ROD_WIDTH)
    goal = np.array([0.40, -0.12])
    out = one(m, "lift-and-drop", s, [*goal, 0.18, goal_yaw])
    in_hand = rotation(-hand_yaw) @ (rod - ee)  # the rod's offset in the hand's frame, before and after
    np.testing.assert_allclose(out.rod(0)[:2], goal + rotation(goal_yaw) @ in_hand, atol=1e-12)
    assert out.rod(0)[3] == pytest.approx(rod_yaw + goal_yaw - hand_yaw - math.pi, abs=1e-12)


def test_pick_place_carries_a_rod_strictly_within_half_its_length(box_task):
    m = AnalyticalPickPlace(box_task)
    half = C.ROD_LENGTH / 2
    params = [0.40, -0.12, 0.18, 0.0]
    at_bound = make_state(ee=(0.0, 0.0, 0.0, 0.0), rod0=(half, 0.0, 0.0, 0.0), rod1=(0.0, 0.3, 0.0, 0.0))
    np.testing.assert_array_equal(one(m, "lift-and-drop", at_bound, params).rod(0), at_bound.rod(0))
    inside = make_state(ee=(0.0, 0.0, 0.0, 0.0), rod0=(0.07, 0.0, 0.0, 0.0), rod1=(0.0, 0.3, 0.0, 0.0))
    np.testing.assert_allclose(one(m, "lift-and-drop", inside, params).rod(0),
                               [0.47, -0.12, C.ROD_HEIGHT / 2, 0.0], atol=1e-12)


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
    # the open drawer spans y from its front (-0.04) back, and x 11.5 cm + its 1 cm wall either side
    for x, y, z in ((0.40, 0.0, C.DRAWER_FLOOR_Z), (0.52, 0.05, C.DRAWER_FLOOR_Z), (0.28, 0.05, C.DRAWER_FLOOR_Z),
                    (0.60, 0.05, 0.0), (0.40, -0.06, 0.0)):
        assert one(m, "lift-and-drop", s, [x, y, 0.18, math.pi / 2]).rod(0)[2] == pytest.approx(z + C.ROD_HEIGHT / 2)


def test_drawer_model_contact_moves_the_drawer_by_the_pull(drawer_task):
    m = AnalyticalDrawer(drawer_task)
    s = make_state(drawer=DRAWER_CLOSED, width=0.07)
    y0 = C.DRAWER_FRONT_Y_CLOSED + 0.02
    params = [0.41, y0, C.DRAWER_FLOOR_Z + 0.04, math.pi / 2, y0 - 0.15]
    out = one(m, "open-drawer", s, params)
    assert out.drawer[1] == pytest.approx(C.DRAWER_FRONT_Y_CLOSED - 0.15)
    np.testing.assert_allclose(out.ee, [0.41, y0 - 0.15, C.DRAWER_FLOOR_Z + 0.04, math.pi / 2])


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


def _touches_front(state: State, params) -> bool:
    """The drawer model's contact rule worked from the finger footprints (planner.geometry): a pad
    whose y extent reaches the front panel (CONTACT_MARGIN behind it at most), within its width, the
    hand between the drawer floor and the front's top, pulling towards -y."""
    from planner.geometry import finger_rects
    from planner.models.analytical import CONTACT_MARGIN

    fx, fy, _ = state.drawer
    x, y, z, yaw, y_open = params
    for pad in finger_rects(x, y, yaw, state.gripper_width):
        ys = pad.corners()[:, 1]
        if (ys.min() <= fy + C.DRAWER_WALL / 2 + CONTACT_MARGIN and ys.max() >= fy - C.DRAWER_WALL / 2
                and abs(pad.cx - fx) <= C.DRAWER_INNER_X / 2 + C.DRAWER_WALL):
            return bool(C.DRAWER_FLOOR_Z < z < C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT and y_open < y)
    return False


def test_drawer_contact_is_where_a_finger_pad_meets_the_front():
    rng = np.random.default_rng(11)
    states, params = [], []
    for _ in range(4000):
        front = (rng.uniform(0.35, 0.45), rng.uniform(0.0, 0.12), 0.045)
        states.append(make_state(drawer=front, width=rng.uniform(0.0, 0.08)))
        x, y = front[0] + rng.uniform(-0.2, 0.2), front[1] + rng.uniform(-0.08, 0.08)
        params.append([x, y, rng.uniform(-0.01, 0.12), rng.uniform(-math.pi, math.pi), y + rng.uniform(-0.2, 0.05)])
    got = AnalyticalDrawer.in_contact(np.stack([s.vec for s in states]), np.array(params))
    want = np.array([_touches_front(s, p) for s, p in zip(states, params)])
    assert np.array_equal(got, want)
    assert 200 < want.sum() < 3800  # both verdicts well represented


def test_pick_place_drops_onto_the_chest_top_over_its_whole_top(drawer_task):
    # the chest spans x 0.40 +- 14 cm and y from 0.17 to 0.59; the drawer (front at -0.04) ends at 0.34
    m = AnalyticalPickPlace(drawer_task)
    s = make_state(ee=(0.4, -0.25, 0.0115, math.pi / 2), rod0=(0.4, -0.25, 0.0115, 0.0), width=C.ROD_WIDTH,
                   drawer=(0.40, -0.04, 0.045))
    for x, y, z in ((0.535, 0.45, C.CHEST_HEIGHT), (0.265, 0.45, C.CHEST_HEIGHT), (0.40, 0.58, C.CHEST_HEIGHT),
                    (0.56, 0.45, 0.0), (0.24, 0.45, 0.0), (0.40, 0.60, 0.0), (0.56, 0.30, 0.0)):
        assert one(m, "lift-and-drop", s, [x, y, 0.18, math.pi / 2]).rod(0)[2] == pytest.approx(z + C.ROD_HEIGHT / 2)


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
