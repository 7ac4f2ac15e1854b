"""The speed-ups of the controller and the recording change no result: the optimized code gives, bit
for bit, what the straightforward code gives (every motor commanded on every tick, every link read
with its own forward-kinematics call) for the same seeds.

benchmarks/fingerprint.py compares whole runs across code versions; this pins the same property in
the test suite, independent of the scene's geometry and the skills' generators.
"""

import numpy as np
import pytest

import planner.world.world as world_module
from planner.models.simulator import SimulatorModel
from planner.reference_plan import run_reference_plan
from planner.skills import generate
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.scene import (
    ARM_FORCE, ARM_JOINTS, ARM_MAX_VELOCITY, FINGER_FORCE, FINGER_JOINTS, JOINT_NAMES, LINK_FRAMES,
)
from planner.records import Frame
from planner.world.world import PybulletWorld


class StraightforwardController(Controller):
    """The controller as first written: all nine motors set on every tick."""

    def command(self, pos, yaw, width):
        pr = self.profile
        target = np.asarray(pos) + np.asarray(pr.ee_bias)
        q = self.solve_ik(target, yaw + pr.yaw_bias)
        force = ARM_FORCE * pr.joint_force_scale
        for j in ARM_JOINTS:
            p.setJointMotorControl2(self.scene.panda, j, p.POSITION_CONTROL, targetPosition=q[j], force=force,
                                    maxVelocity=ARM_MAX_VELOCITY, physicsClientId=self.cid)
        half = min(max(width / 2, 0.0), 0.04)
        for j in FINGER_JOINTS:
            p.setJointMotorControl2(self.scene.panda, j, p.POSITION_CONTROL, targetPosition=half,
                                    force=FINGER_FORCE, physicsClientId=self.cid)

    def _command_without_bias(self, pos, yaw, width):
        q = self.joint_positions()[:7]
        for j in ARM_JOINTS:
            p.setJointMotorControl2(self.scene.panda, j, p.POSITION_CONTROL, targetPosition=q[j], force=ARM_FORCE,
                                    maxVelocity=ARM_MAX_VELOCITY, physicsClientId=self.cid)
        for j in FINGER_JOINTS:
            p.setJointMotorControl2(self.scene.panda, j, p.POSITION_CONTROL, targetPosition=width / 2,
                                    force=FINGER_FORCE, physicsClientId=self.cid)


class StraightforwardWorld(PybulletWorld):
    """The world as first written: each link read with its own call, the base worked out every frame."""

    def frame(self, t):
        cid, panda = self.scene.client, self.scene.panda
        poses = {}
        for name, link in LINK_FRAMES.items():
            if link < 0:
                com_pos, com_q = p.getBasePositionAndOrientation(panda, physicsClientId=cid)
                local_pos, local_q = p.getDynamicsInfo(panda, -1, physicsClientId=cid)[3:5]
                pos, q = p.multiplyTransforms(com_pos, com_q, *p.invertTransform(local_pos, local_q))
            else:
                ls = p.getLinkState(panda, link, computeForwardKinematics=1, physicsClientId=cid)
                pos, q = ls[4], ls[5]
            poses[name] = (tuple(pos), tuple(q))
        for i, body in enumerate(self.scene.rods):
            pos, q = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            poses[f"rod{i}"] = (tuple(pos), tuple(q))
        if self.scene.box is not None:  # the box's link frame, not its centre of mass
            com_pos, com_q = p.getBasePositionAndOrientation(self.scene.box, physicsClientId=cid)
            local_pos, local_q = p.getDynamicsInfo(self.scene.box, -1, physicsClientId=cid)[3:5]
            pos, q = p.multiplyTransforms(com_pos, com_q, *p.invertTransform(local_pos, local_q))
            poses["box"] = (tuple(pos), tuple(q))
        if self.scene.chest is not None:
            ls = p.getLinkState(self.scene.chest, 0, computeForwardKinematics=1, physicsClientId=cid)
            poses["chest"] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
            poses["drawer"] = (tuple(ls[4]), tuple(ls[5]))
        q = self.ctl.joint_positions()
        js = p.getJointStates(panda, list(range(7)) + [9, 10], physicsClientId=cid)
        return Frame(t, poses, JOINT_NAMES, tuple(q), tuple(s[1] for s in js))


def _episode(world: PybulletWorld, task: Task, seed: int):
    run = run_reference_plan(world, task, seed)
    frames = list(world.start_frames) + [f for o in run.outcomes for f in o.info.frames]
    return run, frames


@pytest.mark.parametrize("task_name", ["rod-in-box", "rod-in-drawer"])
def test_world_episode_equals_the_straightforward_code(task_name, monkeypatch):
    task = Task(task_name)
    with PybulletWorld(record=True) as world:
        fast, fast_frames = _episode(world, task, 3)
    monkeypatch.setattr(world_module, "Controller", StraightforwardController)
    with StraightforwardWorld(record=True) as world:
        slow, slow_frames = _episode(world, task, 3)
        assert type(world.ctl) is StraightforwardController
    assert len(fast.outcomes) == len(slow.outcomes) >= 2
    for a, b in zip(fast.outcomes, slow.outcomes):
        assert (a.skill, a.terminated, a.exec_time_s) == (b.skill, b.terminated, b.exec_time_s)
        np.testing.assert_array_equal(a.params, b.params)
        np.testing.assert_array_equal(a.info.true_state.vec, b.info.true_state.vec)
    np.testing.assert_array_equal(fast.final_true.vec, slow.final_true.vec)
    assert len(fast_frames) == len(slow_frames) > 10
    assert fast_frames == slow_frames  # every pose, joint position and velocity, exactly


@pytest.mark.parametrize("task_name", ["rod-in-box", "rod-in-drawer"])
def test_simulator_predictions_equal_the_straightforward_code(task_name):
    task = Task(task_name)
    with PybulletWorld(record=False) as world:
        obs = world.reset(task, 5)
    rng = np.random.default_rng(5)
    skill = task.skills[0]
    cands = np.stack(generate(task, skill, obs, rng, n=2))
    states = np.stack([obs.vec] * len(cands))
    fast = SimulatorModel(task)
    slow = SimulatorModel(task)
    slow.controller_class = StraightforwardController
    try:
        a = fast.predict_batch(skill, states, cands)
        b = slow.predict_batch(skill, states, cands)
        assert type(slow.ctl) is StraightforwardController
        np.testing.assert_array_equal(a, b)
        assert fast.last_terminated == slow.last_terminated
        # and again in the other order: nothing carries over from one prediction to the next
        np.testing.assert_array_equal(fast.predict_batch(skill, states[::-1], cands[::-1]), b[::-1])
    finally:
        fast.close()
        slow.close()
