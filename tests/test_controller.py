"""The skill controller: the waypoints it plans for each skill worked out by hand, the motor commands
it gives (through the profile's bias), and a skill run in a real scene to its termination or its
time limit, with its clock and recorded frames."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from planner import constants as C
from planner.world import controller as controller_module
from planner.world.bullet import p
from planner.world.controller import (
    CONTROL_PERIOD, DROP_WAIT, GRIPPER_TIME, MIN_SEGMENT, PULL_SPEED, SETTLE_MARGIN, TRAVEL_SPEED, TURN_SPEED,
    VERTICAL_SPEED, Controller, _smoothstep,
)
from planner.world.profile import model_profile
from planner.world.scene import ARM_FORCE, ARM_MAX_VELOCITY, FINGER_FORCE, build_scene

BOX = model_profile("rod-in-box")
CLOSED = C.ROD_WIDTH - C.EPS_GRIPPER  # the width Pick closes to and LiftAndDrop carries at


class Posed(Controller):
    """A controller whose hand stands where it is told: plan_segments reads nothing else."""

    def __init__(self, pos, yaw: float, width: float, profile=BOX) -> None:
        super().__init__(SimpleNamespace(client=-1, panda=0), profile)
        self._pos, self._yaw, self._width = np.array(pos, dtype=float), yaw, width

    def ee_pose(self):
        return self._pos.copy(), self._yaw

    def gripper_width(self) -> float:
        return self._width


def segments(ctl, skill, params):
    return [(s.duration, tuple(float(v) for v in s.pos), s.yaw, s.width)
            for s in ctl.plan_segments(skill, np.array(params, dtype=float))]


def expect(got, want):
    assert len(got) == len(want)
    for (d, pos, yaw, w), (d0, pos0, yaw0, w0) in zip(got, want):
        assert d == pytest.approx(d0) and pos == pytest.approx(pos0) and yaw == pytest.approx(yaw0)
        assert w == pytest.approx(w0)


def test_smoothstep_rises_from_rest_to_rest_and_holds_outside_the_segment():
    assert [_smoothstep(u) for u in (-0.5, 0.0, 0.5, 1.0, 1.5)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert _smoothstep(0.1) == pytest.approx(0.028) and _smoothstep(0.9) == pytest.approx(0.972)


@pytest.mark.parametrize("time_step, per_tick", [(2.5e-3, 4), (5e-3, 2), (1e-3, 10), (3e-3, 3), (0.02, 1)])
def test_each_control_tick_is_the_physics_steps_of_ten_milliseconds_and_at_least_one(time_step, per_tick):
    assert Posed((0, 0, 0), 0.0, 0.0, replace(BOX, time_step=time_step)).steps_per_tick == per_tick


def test_pick_opens_rises_travels_turning_descends_and_closes():
    # from a closed hand at 15 cm: open (a full opening's time), rise 3 cm (the shortest segment),
    # travel 25 cm turning 0.8 rad (the turn is slower), descend 15 cm, close on the rod
    ctl = Posed((0.40, 0.00, 0.15), 0.0, 0.02)
    expect(segments(ctl, "pick", (0.55, 0.20, 0.03, 0.8)), [
        (GRIPPER_TIME, (0.40, 0.00, 0.15), 0.0, C.GRIPPER_OPEN_WIDTH),
        (MIN_SEGMENT, (0.40, 0.00, C.Z_FREE), 0.0, C.GRIPPER_OPEN_WIDTH),
        (0.8 / TURN_SPEED, (0.55, 0.20, C.Z_FREE), 0.8, C.GRIPPER_OPEN_WIDTH),
        (0.15 / VERTICAL_SPEED, (0.55, 0.20, 0.03), 0.8, C.GRIPPER_OPEN_WIDTH),
        (GRIPPER_TIME, (0.55, 0.20, 0.03), 0.8, CLOSED),
    ])
    assert (MIN_SEGMENT, 0.8 / TURN_SPEED, 0.15 / VERTICAL_SPEED) == pytest.approx((0.25, 1.0, 0.5))


def test_pick_from_an_open_hand_above_the_free_band_travels_at_its_height():
    # already open: a short hold; already above Z_FREE: no rise, the travel keeps the height
    ctl = Posed((0.40, 0.00, 0.25), 0.0, 0.065)
    expect(segments(ctl, "pick", (0.55, 0.20, 0.03, 0.2)), [
        (0.05, (0.40, 0.00, 0.25), 0.0, C.GRIPPER_OPEN_WIDTH),
        (0.25 / TRAVEL_SPEED, (0.55, 0.20, 0.25), 0.2, C.GRIPPER_OPEN_WIDTH),
        (0.22 / VERTICAL_SPEED, (0.55, 0.20, 0.03), 0.2, C.GRIPPER_OPEN_WIDTH),
        (GRIPPER_TIME, (0.55, 0.20, 0.03), 0.2, CLOSED),
    ])


def test_a_hand_open_less_than_a_centimetre_short_of_full_only_briefly_holds():
    for width0, hold in [(C.GRIPPER_OPEN_WIDTH - 0.0101, GRIPPER_TIME), (C.GRIPPER_OPEN_WIDTH - 0.01, 0.05),
                         (C.GRIPPER_OPEN_WIDTH - 0.0099, 0.05)]:
        ctl = Posed((0.40, 0.00, 0.25), 0.0, width0)
        assert segments(ctl, "pick", (0.40, 0.00, 0.03, 0.0))[0][0] == pytest.approx(hold)


def test_a_turn_of_more_than_half_a_turn_is_timed_and_made_the_way_the_wrist_turns(motors):
    # from the drawer's grasp yaw to a grasp near the wrist's other end: 3.4 rad through 0, not
    # 2.88 rad the short way round (through the half turn the wrist cannot reach)
    ctl = Arriving(settle=0, yaw0=1.6)
    travel = segments(ctl, "pick", (0.4005, 0.00, 0.03, -1.8))[1]
    assert travel[0] == pytest.approx(3.4 / TURN_SPEED) and travel[2] == pytest.approx(-1.8)
    ctl.planned = 5 + 425 + 73 + 30
    ctl.execute("pick", np.array([0.4005, 0.00, 0.03, -1.8]))
    yaws = np.array([y for _, y, _ in ctl.commands[5:430]])
    assert len(ctl.commands) == ctl.planned and np.all(np.diff(yaws) < 0) and yaws[-1] == pytest.approx(-1.8)
    assert np.min(np.abs(yaws)) < 0.01


def test_a_turn_in_place_is_a_segment_of_its_own():
    ctl = Posed((0.40, 0.00, 0.25), 0.0, 0.065)
    expect(segments(ctl, "pick", (0.40, 0.00, 0.03, 0.5))[1:3], [
        (0.5 / TURN_SPEED, (0.40, 0.00, 0.25), 0.5, C.GRIPPER_OPEN_WIDTH),
        (0.22 / VERTICAL_SPEED, (0.40, 0.00, 0.03), 0.5, C.GRIPPER_OPEN_WIDTH),
    ])


@pytest.mark.parametrize("skill, params", [
    ("lift-and-drop", (0.60, -0.10, 0.12, 0.0)), ("open-drawer", (0.60, -0.10, 0.06, 0.0, -0.25))])
def test_a_hand_above_the_free_band_travels_at_its_own_height(skill, params):
    ctl = Posed((0.40, 0.00, 0.30), 0.0, 0.02)
    travel = segments(ctl, skill, params)[0]
    assert travel[1] == pytest.approx((0.60, -0.10, 0.30)) and travel[0] == pytest.approx(
        math.hypot(0.2, 0.1) / TRAVEL_SPEED)


def test_lift_and_drop_carries_closed_descends_opens_and_waits_for_the_drop():
    ctl = Posed((0.50, 0.10, 0.05), 0.3, 0.02)
    expect(segments(ctl, "lift-and-drop", (0.60, -0.10, 0.12, 0.3)), [
        (0.13 / VERTICAL_SPEED, (0.50, 0.10, C.Z_FREE), 0.3, CLOSED),
        (math.hypot(0.1, 0.2) / TRAVEL_SPEED, (0.60, -0.10, C.Z_FREE), 0.3, CLOSED),
        (MIN_SEGMENT, (0.60, -0.10, 0.12), 0.3, CLOSED),  # 6 cm down is shorter than the shortest segment
        (GRIPPER_TIME, (0.60, -0.10, 0.12), 0.3, C.GRIPPER_OPEN_WIDTH),
        (DROP_WAIT, (0.60, -0.10, 0.12), 0.3, C.GRIPPER_OPEN_WIDTH),
    ])


@pytest.mark.parametrize("width0, width", [(0.02, C.W_OPEN), (0.05, 0.05)])
def test_open_drawer_travels_over_the_chest_descends_behind_the_front_and_pulls_slowly(width0, width):
    # the hand keeps its width, opened at least to W_OPEN so the front passes between the fingers
    ctl = Posed((0.40, 0.00, 0.10), 0.0, width0)
    expect(segments(ctl, "open-drawer", (0.45, -0.10, 0.06, math.pi / 2, -0.25)), [
        (0.12 / VERTICAL_SPEED, (0.40, 0.00, C.Z_FREE_DRAWER), 0.0, width),
        ((math.pi / 2) / TURN_SPEED, (0.45, -0.10, C.Z_FREE_DRAWER), math.pi / 2, width),
        (0.16 / VERTICAL_SPEED, (0.45, -0.10, 0.06), math.pi / 2, width),
        (0.15 / PULL_SPEED, (0.45, -0.25, 0.06), math.pi / 2, width),
    ])


def test_an_unknown_skill_is_refused():
    with pytest.raises(ValueError, match="unknown skill 'push'"):
        Posed((0.4, 0.0, 0.2), 0.0, 0.05).plan_segments("push", np.zeros(4))


class Motors:
    """Stands in for pybullet's motor call (recorded) and physics step (nothing moves); everything
    else is pybullet's."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, dict]] = []

    def setJointMotorControl2(self, body, joint, mode, **kw):
        assert mode == p.POSITION_CONTROL
        self.calls.append((joint, kw))

    def stepSimulation(self, physicsClientId):
        assert physicsClientId == -1

    def __getattr__(self, name):
        return getattr(p, name)


class Solving(Posed):
    """Records the pose IK is asked for and answers joint j with j / 10."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.asked: list = []

    def solve_ik(self, pos, yaw):
        self.asked.append((list(pos), yaw))
        return [j / 10 for j in range(7)]


@pytest.fixture
def motors(monkeypatch):
    m = Motors()
    monkeypatch.setattr(controller_module, "p", m)
    return m


def test_a_command_asks_ik_for_the_biased_pose_and_drives_every_joint_with_the_scaled_force(motors):
    profile = replace(BOX, ee_bias=(0.001, -0.002, 0.003), yaw_bias=0.01, joint_force_scale=0.9)
    ctl = Solving((0, 0, 0), 0.0, 0.0, profile)
    ctl.command(np.array([0.5, 0.1, 0.2]), 0.3, 0.05)
    [(target, yaw)] = ctl.asked
    assert target == pytest.approx([0.501, 0.098, 0.203]) and yaw == pytest.approx(0.31)
    arm = [(j, kw) for j, kw in motors.calls if j < 7]
    assert [j for j, _ in arm] == list(range(7))
    for j, kw in arm:
        assert kw["targetPosition"] == j / 10 and kw["force"] == pytest.approx(0.9 * ARM_FORCE)
        assert kw["maxVelocity"] == ARM_MAX_VELOCITY and kw["physicsClientId"] == -1
    fingers = [(j, kw) for j, kw in motors.calls if j >= 7]
    assert [j for j, _ in fingers] == [9, 10]
    assert all(kw["targetPosition"] == pytest.approx(0.025) and kw["force"] == FINGER_FORCE for _, kw in fingers)


def test_fingers_are_commanded_only_when_their_target_changes_and_within_their_travel(motors):
    ctl = Solving((0, 0, 0), 0.0, 0.0)

    def fingers_after(width):
        motors.calls.clear()
        ctl.command(np.zeros(3), 0.0, width)
        return [kw["targetPosition"] for j, kw in motors.calls if j >= 7]

    assert fingers_after(0.05) == pytest.approx([0.025, 0.025])
    assert fingers_after(0.05) == []
    assert fingers_after(0.10) == [0.04, 0.04]
    assert fingers_after(-0.01) == [0.0, 0.0]
    assert fingers_after(0.0) == []


class Arriving(Posed):
    """Records every command; the skill counts as terminated once `settle` commands past the plan
    were given (never if None)."""

    def __init__(self, settle: int | None, yaw0: float = 0.0) -> None:
        super().__init__((0.40, 0.00, 0.25), yaw0, 0.065)
        self.settle, self.commands, self.planned = settle, [], 0

    def command(self, pos, yaw, width):
        self.commands.append((np.array(pos, dtype=float), float(yaw), float(width)))

    def terminated(self, skill, params):
        return self.settle is not None and len(self.commands) >= self.planned + self.settle


PICK = (0.55, 0.20, 0.03, 0.8)
PICK_TICKS = [5, 100, 73, 30]  # a brief hold, a 1 s turning travel, 22 cm down at 0.3 m/s, the close


T0 = 5.0  # the scene's clock when the skill starts: it has run before


def run_pick(motors, settle, **kw):
    ctl = Arriving(settle)
    ctl.planned, ctl.t = sum(PICK_TICKS), T0
    return ctl, ctl.execute("pick", PICK, **kw)


def test_a_new_controllers_clock_starts_at_zero():
    ctl = Posed((0, 0, 0), 0.0, 0.0)
    assert ctl.t == 0.0 and ctl.total_steps == 0


def test_each_segment_is_commanded_tick_by_tick_along_the_smoothstep_to_its_end(motors):
    ctl, res = run_pick(motors, settle=0)
    assert len(ctl.commands) == sum(PICK_TICKS) and res.terminated
    starts = np.cumsum([0] + PICK_TICKS)
    plan = [(np.array(s.pos), s.yaw, s.width) for s in ctl.plan_segments("pick", np.array(PICK))]
    prev_pos, prev_yaw = np.array([0.40, 0.00, 0.25]), 0.0
    for (pos, yaw, width), start, n in zip(plan, starts, PICK_TICKS):
        for k in range(1, n + 1):
            got_pos, got_yaw, got_width = ctl.commands[start + k - 1]
            u = _smoothstep(k / n)
            assert np.allclose(got_pos, prev_pos + u * (pos - prev_pos)) and got_yaw == pytest.approx(
                prev_yaw + u * (yaw - prev_yaw)) and got_width == width
        assert np.allclose(ctl.commands[start + n - 1][0], pos)  # each segment ends on its target
        prev_pos, prev_yaw = pos, yaw
    travel = ctl.commands[starts[1]:starts[2]]
    assert travel[0][1] == pytest.approx(0.8 * _smoothstep(0.01)) and travel[49][1] == pytest.approx(0.4)
    assert res.duration == pytest.approx(sum(PICK_TICKS) * CONTROL_PERIOD)
    assert ctl.total_steps == sum(PICK_TICKS) * ctl.steps_per_tick


def test_after_the_plan_the_last_target_is_held_until_the_skill_terminates(motors):
    ctl, res = run_pick(motors, settle=7)
    assert res.terminated and len(ctl.commands) == sum(PICK_TICKS) + 7
    for pos, yaw, width in ctl.commands[-7:]:
        assert pos.tolist() == [0.55, 0.20, 0.03] and yaw == 0.8 and width == CLOSED
    assert res.duration == pytest.approx((sum(PICK_TICKS) + 7) * CONTROL_PERIOD)


def test_a_skill_that_never_terminates_is_given_up_after_the_settling_margin(motors):
    ctl, res = run_pick(motors, settle=None)
    margin = round(SETTLE_MARGIN / CONTROL_PERIOD)
    assert not res.terminated and len(ctl.commands) == sum(PICK_TICKS) + margin
    assert res.duration == pytest.approx((sum(PICK_TICKS) + margin) * CONTROL_PERIOD)


def frame_times(res) -> list[int]:
    return [round((f.t - T0) / CONTROL_PERIOD) for f in res.frames]  # in ticks since the start


@pytest.mark.parametrize("settle", [0, 3, 7])
def test_frames_are_taken_after_every_tenth_tick_and_at_the_end(motors, settle):
    total = sum(PICK_TICKS) + settle
    _, res = run_pick(motors, settle, record_hz=10.0, frame_fn=lambda t: SimpleNamespace(t=t))
    want = [tick + 1 for tick in range(total) if tick % 10 == 0]
    assert frame_times(res) == want + ([total] if want[-1] != total else [])


def test_frames_faster_than_the_control_rate_are_taken_after_every_tick(motors):
    _, res = run_pick(motors, 0, record_hz=200.0, frame_fn=lambda t: SimpleNamespace(t=t))
    assert frame_times(res) == list(range(1, sum(PICK_TICKS) + 1))


def test_frames_are_taken_only_with_both_a_rate_and_a_frame_function(motors):
    assert run_pick(motors, 0, frame_fn=lambda t: SimpleNamespace(t=t))[1].frames == []
    assert run_pick(motors, 0, record_hz=10.0)[1].frames == []


# --- in a real scene -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scene():
    s = build_scene("rod-in-box", BOX)
    yield s
    p.disconnect(physicsClientId=s.client)


@pytest.fixture
def ctl(scene):
    c = Controller(scene, BOX)
    c.reset_arm((0.45, 0.05, 0.25), 0.4, 0.05)
    return c


def test_reset_puts_the_hand_at_the_pose_at_once_and_the_motors_hold_it_unbiased(ctl):
    pos, yaw = ctl.ee_pose()
    assert np.allclose(pos, (0.45, 0.05, 0.25), atol=1e-3) and yaw == pytest.approx(0.4, abs=1e-3)
    assert ctl.gripper_width() == pytest.approx(0.05, abs=1e-9)
    biased = Controller(ctl.scene, replace(BOX, ee_bias=(0.0, 0.0, 0.05), joint_force_scale=0.5))
    biased.reset_arm((0.45, 0.05, 0.25), 0.4, 0.05)
    biased.step(100)  # held where it was put, not 5 cm higher nor sagging under half the force
    pos, yaw = biased.ee_pose()
    assert np.allclose(pos, (0.45, 0.05, 0.25), atol=2e-3) and yaw == pytest.approx(0.4, abs=5e-3)
    assert biased.gripper_width() == pytest.approx(0.05, abs=2e-3)


def test_the_clock_counts_physics_steps(ctl):
    t0, n0 = ctl.t, ctl.total_steps
    ctl.step(7)
    assert ctl.total_steps - n0 == 7 and ctl.t - t0 == pytest.approx(7 * BOX.time_step)


def ticks(ctl, skill, params) -> int:
    return sum(max(1, round(s.duration / CONTROL_PERIOD)) for s in ctl.plan_segments(skill, np.array(params)))


def test_a_pick_in_free_space_ends_on_its_pose_closed_and_records_a_frame_every_tenth_of_a_second(ctl):
    params = (0.50, 0.15, 0.08, 0.9)
    planned = ticks(ctl, "pick", params)
    t0, n0 = ctl.t, ctl.total_steps
    res = ctl.execute("pick", params, record_hz=10.0, frame_fn=lambda t: SimpleNamespace(t=t))
    assert res.terminated and ctl.terminated("pick", np.array(params))
    pos, yaw = ctl.ee_pose()
    assert np.linalg.norm(pos - params[:3]) < C.EPS_P and abs(yaw - params[3]) < C.EPS_PSI
    assert ctl.gripper_width() <= C.ROD_WIDTH + C.GRIPPER_CLOSED_TOL
    # whole control ticks: the planned ones and a few of the settling margin
    done = round(res.duration / CONTROL_PERIOD)
    assert res.duration == pytest.approx(done * CONTROL_PERIOD) and res.duration == pytest.approx(ctl.t - t0)
    assert planned <= done < planned + round(SETTLE_MARGIN / CONTROL_PERIOD)
    assert ctl.total_steps - n0 == done * ctl.steps_per_tick
    # a frame after the first tick, one every ten ticks, and the last one at the end
    ts = np.array([f.t for f in res.frames]) - t0
    assert ts[0] == pytest.approx(CONTROL_PERIOD) and ts[-1] == pytest.approx(res.duration)
    assert np.allclose(np.diff(ts[:-1]), 10 * CONTROL_PERIOD) and 0 < ts[-1] - ts[-2] <= 10 * CONTROL_PERIOD + 1e-9
    assert len(ts) == math.ceil(done / 10) + (done % 10 != 1)


def test_a_pick_out_of_reach_gives_up_after_the_settling_margin(ctl):
    params = (1.40, 0.00, 0.10, 0.0)
    planned = ticks(ctl, "pick", params)
    res = ctl.execute("pick", params)
    assert not res.terminated and res.frames == []
    assert res.duration == pytest.approx((planned + round(SETTLE_MARGIN / CONTROL_PERIOD)) * CONTROL_PERIOD)
