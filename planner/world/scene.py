"""Builds the pybullet scene of a task: floor, Panda, two rods, and the box or the chest with its drawer.

Used by both the world and the simulator model, each with its own physics
profile, so the geometry has one source: planner.constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.world.bullet import p
import pybullet_data

from planner import constants as C
from planner.state import fold_half_turn
from planner.world.profile import PhysicsProfile

PANDA_URDF = "franka_panda/panda.urdf"
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
EE_LINK = 11  # panda_grasptarget_hand
ARM_LOWER = (-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671)
ARM_UPPER = (2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671)
# Rest pose of the null-space IK: an upright elbow, hand pointing down.
ARM_REST = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, math.pi / 4)
# Each arm motor's force cap, N m: above the URDF's effort limits (87 and 12). The arm tracks its IK
# targets stiffly, as the original's attractor control (stiffness 1000) drives the hand, rather than
# as a torque-limited Panda; the world's profile lowers it by up to 20 % (joint_force_scale).
ARM_FORCE = 200.0
ARM_MAX_VELOCITY = 2.0  # rad/s, under the URDF's 2.175 and 2.61
FINGER_FORCE = 70.0  # N, the Panda gripper's continuous force; with less a rod held near its end slips on fast turns
JOINT_NAMES = (
    "panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4",
    "panda_joint5", "panda_joint6", "panda_joint7", "panda_finger_joint1", "panda_finger_joint2",
)
LINK_FRAMES = {  # /tf frame name -> panda link index (-1 = base)
    "panda_link0": -1, **{f"panda_link{i + 1}": i for i in range(7)},
    "panda_hand": 8, "panda_leftfinger": 9, "panda_rightfinger": 10, "ee": 11,
}


BOX_COM_Z = 0.04  # height of the box's centre of mass above its bottom


@dataclass
class Scene:
    """Body ids of a built scene in one pybullet client."""

    client: int
    task: str
    panda: int
    rods: tuple[int, int]
    box: int | None
    chest: int | None  # the chest; its link 0 is the drawer

    @property
    def has_drawer(self) -> bool:
        return self.chest is not None


def _box_shape(cid: int, half: tuple[float, float, float], pos=(0, 0, 0), vis: bool = False, rgba=None):
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, collisionFramePosition=pos, physicsClientId=cid)
    if not vis:
        return col, -1
    v = p.createVisualShape(p.GEOM_BOX, halfExtents=half, visualFramePosition=pos, rgbaColor=rgba, physicsClientId=cid)
    return col, v


def _compound(cid: int, boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]]) -> int:
    """One collision shape made of boxes (half extents, centre offset)."""
    return p.createCollisionShapeArray(
        shapeTypes=[p.GEOM_BOX] * len(boxes),
        halfExtents=[list(h) for h, _ in boxes],
        collisionFramePositions=[list(c) for _, c in boxes],
        physicsClientId=cid,
    )


def box_walls() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """The box's bottom and four walls (half extents, centre) relative to the box centre on the floor."""
    ix, iy = C.BOX_INNER[0] / 2, C.BOX_INNER[1] / 2
    t, d = C.BOX_WALL, C.BOX_DEPTH
    ox, oy = ix + t, iy + t
    return [
        ((ox, oy, C.BOX_FLOOR_THICK / 2), (0, 0, C.BOX_FLOOR_THICK / 2)),
        ((t / 2, oy, d / 2), (ix + t / 2, 0, d / 2)),
        ((t / 2, oy, d / 2), (-ix - t / 2, 0, d / 2)),
        ((ix, t / 2, d / 2), (0, iy + t / 2, d / 2)),
        ((ix, t / 2, d / 2), (0, -iy - t / 2, d / 2)),
    ]


def chest_walls() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """Chest sides, back and top panel, in world coordinates (the chest base sits at the origin)."""
    cx, y0, depth, hgt, t = C.CHEST_CENTER_X, C.CHEST_FRONT_Y, C.CHEST_DEPTH, C.CHEST_HEIGHT, C.CHEST_WALL
    inner_half = C.CHEST_INNER_HALF_X
    yc = y0 + depth / 2
    return [
        ((t / 2, depth / 2, hgt / 2), (cx + inner_half + t / 2, yc, hgt / 2)),
        ((t / 2, depth / 2, hgt / 2), (cx - inner_half - t / 2, yc, hgt / 2)),
        ((inner_half + t, t / 2, hgt / 2), (cx, y0 + depth - t / 2, hgt / 2)),
        ((inner_half + t, depth / 2, t / 2), (cx, yc, hgt - t / 2)),
    ]


def drawer_parts() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """Drawer front, bottom, sides and back relative to the front panel's centre (the drawer link frame)."""
    fz = C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT / 2  # front centre height
    t, L, hx = C.DRAWER_WALL, C.DRAWER_LENGTH, C.DRAWER_INNER_X / 2
    bottom_z = C.DRAWER_BOTTOM_Z + C.DRAWER_BOTTOM_THICK / 2 - fz
    side_z = C.DRAWER_FLOOR_Z + C.DRAWER_SIDE_HEIGHT / 2 - fz
    yc = t / 2 + L / 2
    return [
        ((hx + t, t / 2, C.DRAWER_FRONT_HEIGHT / 2), (0, 0, 0)),
        ((hx + t, L / 2, C.DRAWER_BOTTOM_THICK / 2), (0, yc, bottom_z)),
        ((t / 2, L / 2, C.DRAWER_SIDE_HEIGHT / 2), (hx + t / 2, yc, side_z)),
        ((t / 2, L / 2, C.DRAWER_SIDE_HEIGHT / 2), (-hx - t / 2, yc, side_z)),
        ((hx, t / 2, C.DRAWER_SIDE_HEIGHT / 2), (0, L - t / 2 + t / 2, side_z)),
    ]


def drawer_front_closed() -> tuple[float, float, float]:
    return (C.CHEST_CENTER_X, C.DRAWER_FRONT_Y_CLOSED, C.DRAWER_BOTTOM_Z + C.DRAWER_FRONT_HEIGHT / 2)


def build_scene(task: str, profile: PhysicsProfile, *, visual: bool = False) -> Scene:
    """A new DIRECT client holding the task's scene with the given physics profile."""
    return populate_scene(p.connect(p.DIRECT), task, profile, visual=visual)


def populate_scene(cid: int, task: str, profile: PhysicsProfile, *, visual: bool = False) -> Scene:
    """The task's scene in an empty client (new, or just reset with resetSimulation)."""
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    p.setGravity(0, 0, -9.81, physicsClientId=cid)
    p.setPhysicsEngineParameter(
        fixedTimeStep=profile.time_step,
        numSolverIterations=profile.solver_iterations,
        deterministicOverlappingPairs=1,
        physicsClientId=cid,
    )
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    floor = p.createMultiBody(0, plane, physicsClientId=cid)
    p.changeDynamics(floor, -1, lateralFriction=0.6, physicsClientId=cid)

    flags = 0 if visual else p.URDF_IGNORE_VISUAL_SHAPES
    panda = p.loadURDF(PANDA_URDF, [0, 0, 0], useFixedBase=True, flags=flags, physicsClientId=cid)
    for j in FINGER_JOINTS:
        p.changeDynamics(panda, j, lateralFriction=profile.finger_friction, spinningFriction=0.001,
                         physicsClientId=cid)

    rods = []
    for i in range(2):
        col, vis = _box_shape(cid, C.ROD_HALF_EXTENTS, vis=visual, rgba=[0.8, 0.3 + 0.4 * i, 0.2, 1])
        body = p.createMultiBody(profile.rod_mass[i], col, vis, [0.5, 0.3 * i, C.ROD_HEIGHT / 2], physicsClientId=cid)
        p.changeDynamics(
            body, -1, lateralFriction=profile.rod_friction[i], restitution=profile.rod_restitution[i],
            spinningFriction=profile.rod_torsional_friction, rollingFriction=1e-5, physicsClientId=cid,
        )
        rods.append(body)

    box = chest = None
    if task == "rod-in-box":
        # free on the table, as on the real robot (a side grasp pushed it over there); its centre of
        # mass sits low, where the bottom and the lower walls are
        col = _compound(cid, box_walls())
        box = p.createMultiBody(profile.box_mass, col, -1, [C.BOX_CENTER[0], C.BOX_CENTER[1], 0],
                                baseInertialFramePosition=[0, 0, BOX_COM_Z], physicsClientId=cid)
        p.changeDynamics(box, -1, lateralFriction=0.7, restitution=0.05, physicsClientId=cid)
    elif task == "rod-in-drawer":
        chest_col = _compound(cid, chest_walls())
        drawer_col = _compound(cid, drawer_parts())
        chest = p.createMultiBody(
            baseMass=0, baseCollisionShapeIndex=chest_col, basePosition=[0, 0, 0],
            linkMasses=[0.5], linkCollisionShapeIndices=[drawer_col], linkVisualShapeIndices=[-1],
            linkPositions=[list(drawer_front_closed())], linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0.19, -0.02]], linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0], linkJointTypes=[p.JOINT_PRISMATIC], linkJointAxis=[[0, -1, 0]],
            physicsClientId=cid,
        )
        p.changeDynamics(chest, 0, jointLowerLimit=0.0, jointUpperLimit=C.DRAWER_TRAVEL,
                         jointDamping=profile.drawer_damping, lateralFriction=0.5, physicsClientId=cid)
        # Joint friction: a velocity motor with target 0 and a small maximum force.
        p.setJointMotorControl2(chest, 0, p.VELOCITY_CONTROL, targetVelocity=0,
                                force=profile.drawer_joint_friction, physicsClientId=cid)
    else:
        raise ValueError(f"unknown task {task!r}")
    # Sleeping bodies break the determinism of save/restore; nothing here should ever sleep.
    for body in (floor, panda, *rods, *(b for b in (box, chest) if b is not None)):
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=cid)
    return Scene(cid, task, panda, (rods[0], rods[1]), box, chest)


def base_link_pose(cid: int, body: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A body's base link frame in the world: pybullet reports the base's centre of mass instead."""
    com_pos, com_q = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    local_pos, local_q = p.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
    pos, q = p.multiplyTransforms(com_pos, com_q, *p.invertTransform(local_pos, local_q))
    return tuple(pos), tuple(q)


def yaw_of_quat(q) -> float:
    """Heading of a body's local x axis in the world xy plane."""
    m = p.getMatrixFromQuaternion(q)
    return math.atan2(m[3], m[0])


def ee_quat(yaw: float) -> tuple[float, float, float, float]:
    """Hand pointing down with its x axis at `yaw` in the world."""
    return p.getQuaternionFromEuler([math.pi, 0.0, yaw])


def rod_yaw(q) -> float:
    """Rod heading folded into [-pi/2, pi/2): a rod looks the same turned by pi."""
    return float(fold_half_turn(yaw_of_quat(q)))


def rod_quat(yaw: float):
    return p.getQuaternionFromEuler([0.0, 0.0, yaw])
