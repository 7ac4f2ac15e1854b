"""Low-level skill control in pybullet: smooth Cartesian waypoints tracked by IK and joint position control.

Pick and LiftAndDrop travel in the obstacle-free z band (Z_FREE); OpenDrawer
travels higher, descends behind the drawer front and pulls along -y. The same
controller runs in the world and in the simulator model; only the physics
profile differs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from planner.world.bullet import p

from planner import constants as C
from planner.records import Frame
from planner.skills import terminated
from planner.world.profile import PhysicsProfile
from planner.world.scene import (
    ARM_FORCE, ARM_JOINTS, ARM_LOWER, ARM_MAX_VELOCITY, ARM_REST, ARM_UPPER, EE_LINK, FINGER_FORCE,
    FINGER_JOINTS, Scene, ee_quat, yaw_of_quat,
)

CONTROL_PERIOD = 0.01  # s between IK updates
TRAVEL_SPEED = 0.40  # m/s of Cartesian travel
VERTICAL_SPEED = 0.30
PULL_SPEED = 0.12
TURN_SPEED = 0.8  # rad/s of wrist turn: faster turns let a rod held near its end slip in the fingers
MIN_SEGMENT = 0.25  # s
GRIPPER_TIME = 0.30  # s to open or close
DROP_WAIT = 0.35  # s for a dropped rod to settle
SETTLE_MARGIN = 1.0  # s the controller may hold the final target before giving up

_IK_LOWER = list(ARM_LOWER) + [0.0, 0.0]
_IK_UPPER = list(ARM_UPPER) + [0.04, 0.04]
_IK_RANGE = [u - l for l, u in zip(_IK_LOWER, _IK_UPPER)]
_IK_REST = list(ARM_REST) + [0.02, 0.02]


@dataclass
class Segment:
    """Smoothstep motion from the previous target to `pos`/`yaw`, with the gripper commanded to `width`."""

    duration: float
    pos: np.ndarray
    yaw: float
    width: float


@dataclass
class ExecResult:
    terminated: bool
    duration: float  # simulated seconds
    frames: list[Frame] = field(default_factory=list)


def _smoothstep(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


class Controller:
    """Runs skills in one scene. Owns nothing but the scene's client."""

    def __init__(self, scene: Scene, profile: PhysicsProfile) -> None:
        self.scene = scene
        self.profile = profile
        self.cid = scene.client
        self.steps_per_tick = max(1, round(CONTROL_PERIOD / profile.time_step))
        self.t = 0.0  # simulated time since the scene was reset
        self.total_steps = 0
        # per-tick constants of command(): the biased force and target offsets of the profile
        self._arm_force = ARM_FORCE * profile.joint_force_scale
        self._ee_bias = tuple(float(b) for b in profile.ee_bias)
        # the finger motors' last command (target, force): the fingers' target changes only between
        # segments, and setting a motor to the target it already has is a no-op for the physics
        self._finger_cmd: tuple[float, float] | None = None

    # --- reading the scene ---------------------------------------------------------------
    def ee_pose(self) -> tuple[np.ndarray, float]:
        ls = p.getLinkState(self.scene.panda, EE_LINK, computeForwardKinematics=1, physicsClientId=self.cid)
        return np.array(ls[4]), yaw_of_quat(ls[5])

    def gripper_width(self) -> float:
        js = p.getJointStates(self.scene.panda, FINGER_JOINTS, physicsClientId=self.cid)
        return float(js[0][0] + js[1][0])

    def joint_positions(self) -> list[float]:
        js = p.getJointStates(self.scene.panda, list(ARM_JOINTS) + list(FINGER_JOINTS), physicsClientId=self.cid)
        return [s[0] for s in js]

    # --- commanding ------------------------------------------------------------------
    def solve_ik(self, pos, yaw: float) -> list[float]:
        sol = p.calculateInverseKinematics(
            self.scene.panda, EE_LINK, list(pos), ee_quat(yaw),
            lowerLimits=_IK_LOWER, upperLimits=_IK_UPPER, jointRanges=_IK_RANGE, restPoses=_IK_REST,
            maxNumIterations=20, physicsClientId=self.cid,
        )
        return list(sol[:7])

    def command(self, pos, yaw: float, width: float) -> None:
        """Joint position targets for the hand at `pos`/`yaw` (through the profile's bias), fingers at `width`."""
        b = self._ee_bias
        target = [float(pos[0]) + b[0], float(pos[1]) + b[1], float(pos[2]) + b[2]]
        q = self.solve_ik(target, yaw + self.profile.yaw_bias)
        set_motor, panda, cid, force = p.setJointMotorControl2, self.scene.panda, self.cid, self._arm_force
        for j in ARM_JOINTS:  # velocity cap keeps big IK jumps smooth
            set_motor(panda, j, p.POSITION_CONTROL, targetPosition=q[j], force=force,
                      maxVelocity=ARM_MAX_VELOCITY, physicsClientId=cid)
        self._command_fingers(min(max(width / 2, 0.0), 0.04))

    def _command_fingers(self, half: float) -> None:
        if self._finger_cmd == (half, FINGER_FORCE):
            return
        for j in FINGER_JOINTS:
            p.setJointMotorControl2(self.scene.panda, j, p.POSITION_CONTROL, targetPosition=half,
                                    force=FINGER_FORCE, physicsClientId=self.cid)
        self._finger_cmd = (half, FINGER_FORCE)

    def reset_arm(self, pos, yaw: float, width: float) -> None:
        """Put the arm at a pose at once (IK from the rest pose), motors holding it."""
        for j, q in zip(ARM_JOINTS, ARM_REST):
            p.resetJointState(self.scene.panda, j, q, physicsClientId=self.cid)
        for _ in range(3):  # IK from the rest pose, refined
            q = self.solve_ik(pos, yaw)
            for j, qj in zip(ARM_JOINTS, q):
                p.resetJointState(self.scene.panda, j, qj, physicsClientId=self.cid)
        for j in FINGER_JOINTS:
            p.resetJointState(self.scene.panda, j, width / 2, physicsClientId=self.cid)
        self._command_without_bias(pos, yaw, width)

    def _command_without_bias(self, pos, yaw, width) -> None:
        q = self.joint_positions()[:7]
        for j in ARM_JOINTS:
            p.setJointMotorControl2(self.scene.panda, j, p.POSITION_CONTROL, targetPosition=q[j], force=ARM_FORCE,
                                    maxVelocity=ARM_MAX_VELOCITY, physicsClientId=self.cid)
        self._finger_cmd = None
        self._command_fingers(width / 2)

    def step(self, n: int) -> None:
        step, cid = p.stepSimulation, self.cid
        for _ in range(n):
            step(physicsClientId=cid)
        self.total_steps += n
        self.t += n * self.profile.time_step

    # --- skills -----------------------------------------------------------------------
    def plan_segments(self, skill: str, params: np.ndarray) -> list[Segment]:
        pos0, yaw0 = self.ee_pose()
        width0 = self.gripper_width()
        segs: list[Segment] = []
        cur = pos0.copy()
        cur_yaw = yaw0

        def move(to, yaw, width, speed=TRAVEL_SPEED):
            nonlocal cur, cur_yaw
            to = np.asarray(to, dtype=float)
            dist = float(np.linalg.norm(to - cur))
            # the turn execute() makes: yaws are interpolated unwrapped, the way the wrist turns (its
            # range ends short of a half turn either side), so a turn of more than pi is not timed short
            turn = abs(yaw - cur_yaw)
            if dist < 1e-3 and turn < 1e-3:
                return  # already there
            dur = max(MIN_SEGMENT, dist / speed, turn / TURN_SPEED)
            segs.append(Segment(dur, to, yaw, width))
            cur, cur_yaw = to, yaw

        def hold(width, dur):
            segs.append(Segment(dur, cur.copy(), cur_yaw, width))

        if skill == "pick":
            x, y, z, yaw = params
            hold(C.GRIPPER_OPEN_WIDTH, GRIPPER_TIME if width0 < C.GRIPPER_OPEN_WIDTH - 0.01 else 0.05)
            move([cur[0], cur[1], max(C.Z_FREE, cur[2])], cur_yaw, C.GRIPPER_OPEN_WIDTH, VERTICAL_SPEED)
            move([x, y, max(C.Z_FREE, cur[2])], yaw, C.GRIPPER_OPEN_WIDTH)
            move([x, y, z], yaw, C.GRIPPER_OPEN_WIDTH, VERTICAL_SPEED)
            hold(C.ROD_WIDTH - C.EPS_GRIPPER, GRIPPER_TIME)
        elif skill == "lift-and-drop":
            x, y, z, yaw = params
            closed = C.ROD_WIDTH - C.EPS_GRIPPER
            move([cur[0], cur[1], max(C.Z_FREE, cur[2])], cur_yaw, closed, VERTICAL_SPEED)
            move([x, y, max(C.Z_FREE, cur[2])], yaw, closed)
            move([x, y, z], yaw, closed, VERTICAL_SPEED)
            hold(C.GRIPPER_OPEN_WIDTH, GRIPPER_TIME)
            hold(C.GRIPPER_OPEN_WIDTH, DROP_WAIT)
        elif skill == "open-drawer":
            x, y, z, yaw, y_final = params
            w = max(width0, C.W_OPEN)
            move([cur[0], cur[1], max(C.Z_FREE_DRAWER, cur[2])], cur_yaw, w, VERTICAL_SPEED)
            move([x, y, max(C.Z_FREE_DRAWER, cur[2])], yaw, w)
            move([x, y, z], yaw, w, VERTICAL_SPEED)
            move([x, y_final, z], yaw, w, PULL_SPEED)
        else:
            raise ValueError(f"unknown skill {skill!r}")
        return segs

    def terminated(self, skill: str, params: np.ndarray) -> bool:
        pos, yaw = self.ee_pose()
        return terminated(skill, params, pos, yaw, self.gripper_width())

    def execute(self, skill: str, params: np.ndarray, record_hz: float | None = None,
                frame_fn=None) -> ExecResult:
        """Run a skill to its termination or its time limit."""
        params = np.asarray(params, dtype=float)
        segs = self.plan_segments(skill, params)
        t_start = self.t
        frames: list[Frame] = []
        record_every = None if record_hz is None else max(1, round(1.0 / (record_hz * CONTROL_PERIOD)))
        tick = 0
        prev_pos, prev_yaw = self.ee_pose()
        prev_pos = prev_pos.copy()
        prev_yaw = float(prev_yaw)
        for seg in segs:
            n_ticks = max(1, round(seg.duration / CONTROL_PERIOD))
            for k in range(1, n_ticks + 1):
                u = _smoothstep(k / n_ticks)
                self.command(prev_pos + u * (seg.pos - prev_pos), prev_yaw + u * (seg.yaw - prev_yaw), seg.width)
                self.step(self.steps_per_tick)
                if record_every and tick % record_every == 0 and frame_fn:
                    frames.append(frame_fn(self.t))
                tick += 1
            prev_pos, prev_yaw = seg.pos, seg.yaw
        done = self.terminated(skill, params)
        limit = round(SETTLE_MARGIN / CONTROL_PERIOD)
        k = 0
        while not done and k < limit:
            self.command(prev_pos, prev_yaw, segs[-1].width)
            self.step(self.steps_per_tick)
            if record_every and tick % record_every == 0 and frame_fn:
                frames.append(frame_fn(self.t))
            tick += 1
            k += 1
            done = self.terminated(skill, params)
        if frame_fn and record_every and (not frames or frames[-1].t < self.t - 1e-9):
            frames.append(frame_fn(self.t))
        return ExecResult(done, self.t - t_start, frames)
