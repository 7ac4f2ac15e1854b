"""The world: a pybullet stand-in for the real robot, behind the `World` interface.

`reset(task, seed)` draws the episode's start state and reality-gap profile
from the seed; `execute(skill, params)` runs the skill's controller and
returns the observed (noisy) next state. The true state stays available for
judging success; models only ever see observed states.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner import constants as C
from planner.records import Frame
from planner.skills import check_params
from planner.state import DRAWER, EE, GRIPPER, ROD0, ROD1, ROD_YAWS, State, fold_half_turn
from planner.tasks import Task
from planner.world.bullet import p
from planner.world.controller import Controller
from planner.world.judge import rod_in_goal_true
from planner.world.profile import PhysicsProfile, WorldProfileRanges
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

    start_frames: list[Frame]  # /tf and /joint_states at the start of the episode (empty unless recording)

    def reset(self, task: Task, seed: int) -> State: ...

    def execute(self, skill: str, params: np.ndarray) -> tuple[State, StepInfo]: ...

    def goal_reached(self) -> bool: ...

    def true_state(self) -> State: ...

    def profile_dict(self) -> dict: ...


class WorldError(RuntimeError):
    """The world used out of order: before `reset`, or after `close`."""


class Phase(enum.Enum):
    NOT_STARTED = "not started"
    RUNNING = "running"
    CLOSED = "closed"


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
        self.phase = Phase.NOT_STARTED
        self.start_frames: list[Frame] = []
        self._base_frame: tuple | None = None  # the Panda base's link frame in the current scene

    def _running(self, action: str) -> None:
        if self.phase is Phase.NOT_STARTED:
            raise WorldError(f"cannot {action}: the world is not started; call reset(task, seed) first")
        if self.phase is Phase.CLOSED:
            raise WorldError(f"cannot {action}: the world is closed; use a new PybulletWorld")

    def _disconnect(self) -> None:
        if self.phase is Phase.RUNNING:
            p.disconnect(physicsClientId=self.scene.client)

    def close(self) -> None:
        """Release the physics client; every later call but close() raises WorldError."""
        self._disconnect()
        self.phase = Phase.CLOSED

    def __enter__(self) -> "PybulletWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- World interface ---------------------------------------------------------------
    def reset(self, task: Task, seed: int, *, profile_seed: int | None = None) -> State:
        """A new episode: the start state and observation noise of `seed`, under the physics profile
        of `profile_seed` (by default `seed`'s own), so a plan can be replayed from its start in
        other worlds (benchmarks/step_risk.py)."""
        profile_seed = seed if profile_seed is None else profile_seed
        for name, value in (("seed", seed), ("profile_seed", profile_seed)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise ValueError(f"{name} must be an integer, got {value!r}")
        if self.phase is Phase.CLOSED:
            self._running("reset")
        self._disconnect()  # a new episode: a new scene
        start_rng, _, obs_rng = seed_rngs(int(seed))
        profile_rng = seed_rngs(int(profile_seed))[1]
        self.task = task
        self.profile: PhysicsProfile = self.ranges.draw(profile_rng)
        self._obs_rng = obs_rng
        self.scene: Scene = build_scene(task.name, self.profile)
        self.phase = Phase.RUNNING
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
        self._running("execute a skill")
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
        self._running("read the true state")
        return read_state(self.scene, self.ctl)

    def goal_reached(self) -> bool:
        """Success judged on the world's full true poses (the rod's eight corners, the box's real pose)."""
        self._running("judge the goal")
        return rod_in_goal_true(self.scene, self.task)

    def observe(self) -> State:
        """The true state seen through perception noise (positions, yaws, gripper width)."""
        self._running("observe")
        v = self.true_state().vec.copy()
        rng, pr = self._obs_rng, self.profile
        for pose in (EE, ROD0, ROD1):  # x, y, z then yaw
            v[pose.start:pose.start + 3] += rng.normal(0.0, pr.obs_pos_sigma, 3)
            v[pose.start + 3] += rng.normal(0.0, pr.obs_yaw_sigma)
        v[list(ROD_YAWS)] = fold_half_turn(v[list(ROD_YAWS)])
        v[GRIPPER] += rng.normal(0.0, pr.obs_width_sigma)
        if self.task.has_drawer:
            v[DRAWER] += rng.normal(0.0, pr.obs_pos_sigma, 3)
        return State(v)

    def frame(self, t: float) -> Frame:
        """Poses of the Panda links and the objects, and the joint states, for /tf and /joint_states."""
        self._running("record a frame")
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
        self._running("report the profile")
        return self.profile.to_dict()
