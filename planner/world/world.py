"""The world: a pybullet stand-in for the real robot, behind the `World` interface.

`reset(task, seed)` draws the episode's start state and reality-gap profile
from the seed; `execute(skill, params)` runs the skill's controller and
returns the observed (noisy) next state. The true state stays available for
judging success; models only ever see observed states.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Protocol


import numpy as np
from planner.world.bullet import p

from planner import constants as C
from planner.records import Frame
from planner.skills import check_params
from planner.state import State
from planner.tasks import Task
from planner.world.controller import Controller
from planner.world.profile import PhysicsProfile, WorldProfileRanges
from planner.world.judge import rod_in_goal_true
from planner.world.scene import ARM_JOINTS, FINGER_JOINTS, JOINT_NAMES, LINK_FRAMES, Scene, base_link_pose, build_scene
from planner.world.sync import place_rod, read_state

RECORD_HZ = 25.0  # /tf and /joint_states samples per simulated second
SETTLE_STEPS_S = 0.3  # let the scene come to rest after a reset
_LINKS = sorted({link for link in LINK_FRAMES.values() if link >= 0})  # the Panda links a frame holds
_JOINTS = [*ARM_JOINTS, *FINGER_JOINTS]  # in JOINT_NAMES order


@dataclass
class StepInfo:
    terminated: bool
    exec_time_s: float  # simulated seconds
    wall_time_s: float
    true_state: State
    frames: list[Frame] = field(default_factory=list)
    t_start: float = 0.0
    t_end: float = 0.0


class World(Protocol):
    """What a robot (simulated here, real elsewhere) offers the pipeline."""

    def reset(self, task: Task, seed: int) -> State: ...

    def execute(self, skill: str, params: np.ndarray) -> tuple[State, StepInfo]: ...

    def goal_reached(self) -> bool: ...


def seed_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent streams for the start state, the physics profile and the observation noise."""
    ss = np.random.SeedSequence(int(seed))
    a, b, c = ss.spawn(3)
    return np.random.default_rng(a), np.random.default_rng(b), np.random.default_rng(c)


class PybulletWorld:
    """The Franka scene in pybullet with a per-episode reality-gap profile."""

    def __init__(self, ranges: WorldProfileRanges | None = None, record: bool = True) -> None:
        self.ranges = ranges or WorldProfileRanges()
        self.record = record
        self.scene: Scene | None = None
        self.ctl: Controller | None = None
        self.task: Task | None = None
        self.profile: PhysicsProfile | None = None
        self._obs_rng: np.random.Generator | None = None
        self.start_frames: list[Frame] = []
        self._base_frame: tuple | None = None  # the Panda base's link frame in the current scene

    def close(self) -> None:
        if self.scene is not None:
            p.disconnect(physicsClientId=self.scene.client)
            self.scene = None

    def __enter__(self) -> "PybulletWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- World interface ---------------------------------------------------------------
    def reset(self, task: Task, seed: int) -> State:
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        self.close()
        start_rng, profile_rng, obs_rng = seed_rngs(int(seed))
        self.task = task
        self.profile = self.ranges.draw(profile_rng)
        self._obs_rng = obs_rng
        self.scene = build_scene(task.name, self.profile)
        self._base_frame = None
        self.ctl = Controller(self.scene, self.profile)
        start = task.sample_start(start_rng)
        for i, (x, y, yaw) in enumerate(start.rods):
            place_rod(self.scene, i, x, y, C.ROD_HEIGHT / 2, yaw)
        self.ctl.reset_arm(start.ee[:3], start.ee[3], start.gripper_width)
        self.ctl.step(round(SETTLE_STEPS_S / self.profile.time_step))
        self.ctl.t = 0.0
        self.start_frames = [self.frame(0.0)] if self.record else []
        return self.observe()

    def execute(self, skill: str, params) -> tuple[State, StepInfo]:
        if self.ctl is None:
            raise RuntimeError("reset the world before executing a skill")
        a = check_params(skill, params)
        t0 = time.perf_counter()
        t_start = self.ctl.t
        res = self.ctl.execute(skill, a, record_hz=RECORD_HZ if self.record else None,
                               frame_fn=self.frame if self.record else None)
        info = StepInfo(res.terminated, res.duration, time.perf_counter() - t0, self.true_state(),
                        res.frames, t_start, self.ctl.t)
        return self.observe(), info

    # --- state -------------------------------------------------------------------------------
    def true_state(self) -> State:
        assert self.scene is not None and self.ctl is not None
        return read_state(self.scene, self.ctl)

    def goal_reached(self) -> bool:
        """Success judged on the world's full true poses (the rod's eight corners, the box's real pose)."""
        assert self.scene is not None and self.task is not None
        return rod_in_goal_true(self.scene, self.task)

    def observe(self) -> State:
        """The true state seen through perception noise (positions, yaws, gripper width)."""
        assert self.profile is not None and self._obs_rng is not None
        v = self.true_state().vec.copy()
        rng, pr = self._obs_rng, self.profile
        for base in (0, 4, 8):
            v[base:base + 3] += rng.normal(0.0, pr.obs_pos_sigma, 3)
            v[base + 3] += rng.normal(0.0, pr.obs_yaw_sigma)
        v[4 + 3] = (v[4 + 3] + np.pi / 2) % np.pi - np.pi / 2
        v[8 + 3] = (v[8 + 3] + np.pi / 2) % np.pi - np.pi / 2
        v[12] += rng.normal(0.0, pr.obs_width_sigma)
        if self.task is not None and self.task.has_drawer:
            v[13:16] += rng.normal(0.0, pr.obs_pos_sigma, 3)
        return State(v)

    def frame(self, t: float) -> Frame:
        """Poses of the Panda links and the objects, and the joint states, for /tf and /joint_states."""
        assert self.scene is not None and self.ctl is not None
        cid, panda = self.scene.client, self.scene.panda
        if self._base_frame is None:
            # the base pose pybullet reports is its centre of mass, not the link frame; the base is
            # fixed, so its link frame is worked out once per scene
            self._base_frame = base_link_pose(cid, panda)
        # all links in one call, with one forward-kinematics pass
        states = p.getLinkStates(panda, _LINKS, computeForwardKinematics=1, physicsClientId=cid)
        by_link = {link: (tuple(ls[4]), tuple(ls[5])) for link, ls in zip(_LINKS, states)}
        poses = {name: (self._base_frame if link < 0 else by_link[link]) for name, link in LINK_FRAMES.items()}
        for i, body in enumerate(self.scene.rods):
            pos, q = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            poses[f"rod{i}"] = (tuple(pos), tuple(q))
        if self.scene.box is not None:
            poses["box"] = base_link_pose(cid, self.scene.box)
        if self.scene.chest is not None:
            ls = p.getLinkState(self.scene.chest, 0, computeForwardKinematics=1, physicsClientId=cid)
            poses["chest"] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
            poses["drawer"] = (tuple(ls[4]), tuple(ls[5]))
        js = p.getJointStates(panda, _JOINTS, physicsClientId=cid)
        return Frame(t, poses, JOINT_NAMES, tuple(s[0] for s in js), tuple(s[1] for s in js))

    def profile_dict(self) -> dict:
        assert self.profile is not None
        return self.profile.to_dict()
