"""Physics profiles: the world (a stand-in for reality) and the simulator model.

The world differs from the model the way reality differs from a simulator:
finer time step, more solver iterations, rod properties drawn from wider
ranges, drawer friction and damping the model does not know, tracking error
of the arm controller and noise on what is observed. Every knob is named here
and drawn from the episode's seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from planner.constants import ROD_NOMINAL_MASS


@dataclass(frozen=True)
class PhysicsProfile:
    """Settings of one pybullet scene."""

    time_step: float
    solver_iterations: int
    contact_offset: float  # unused by pybullet's default shapes except as collision margin
    rod_mass: tuple[float, float]  # per rod, kg
    rod_friction: tuple[float, float]
    rod_restitution: tuple[float, float]
    rod_torsional_friction: float
    finger_friction: float
    drawer_joint_friction: float  # N, a velocity motor with this max force
    drawer_damping: float
    box_mass: float  # kg; the box stands free on the table (0: fixed, as the simulator model has it)
    # controller imperfections (zero for the model)
    ee_bias: tuple[float, float, float]  # m, constant offset of the commanded position
    yaw_bias: float  # rad
    joint_force_scale: float  # scales the arm's motor force
    # observation noise (zero for the model)
    obs_pos_sigma: float
    obs_yaw_sigma: float
    obs_width_sigma: float

    def __post_init__(self) -> None:
        if not (0 < self.time_step <= 0.02):
            raise ValueError(f"time_step must be in (0, 0.02] s, got {self.time_step}")
        if self.solver_iterations < 1:
            raise ValueError("solver_iterations must be >= 1")
        if min(self.rod_mass) <= 0 or self.box_mass < 0:
            raise ValueError("rod masses must be positive and the box mass not negative")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class WorldProfileRanges:
    """Ranges the world draws its per-episode profile from (the reality gap)."""

    time_step: float = 1e-3
    solver_iterations: int = 60
    rod_mass: tuple[float, float] = (0.040, 0.065)
    rod_friction: tuple[float, float] = (0.35, 0.75)
    rod_restitution: tuple[float, float] = (0.0, 0.25)
    rod_torsional_friction: float = 1e-4
    finger_friction: float = 1.5
    drawer_joint_friction: tuple[float, float] = (0.5, 2.5)
    drawer_damping: tuple[float, float] = (2.0, 8.0)
    box_mass: tuple[float, float] = (0.4, 0.8)
    ee_bias_sigma: float = 0.002
    yaw_bias_sigma: float = 0.01
    joint_force_scale: tuple[float, float] = (0.8, 1.0)
    obs_pos_sigma: float = 0.003
    obs_yaw_sigma: float = 0.0175  # about a degree
    obs_width_sigma: float = 0.0005

    def draw(self, rng: np.random.Generator) -> PhysicsProfile:
        u = lambda r: float(rng.uniform(*r))  # noqa: E731 - tiny local helper
        return PhysicsProfile(
            time_step=self.time_step,
            solver_iterations=self.solver_iterations,
            contact_offset=1e-3,
            rod_mass=(u(self.rod_mass), u(self.rod_mass)),
            rod_friction=(u(self.rod_friction), u(self.rod_friction)),
            rod_restitution=(u(self.rod_restitution), u(self.rod_restitution)),
            rod_torsional_friction=self.rod_torsional_friction,
            finger_friction=self.finger_friction,
            drawer_joint_friction=u(self.drawer_joint_friction),
            drawer_damping=u(self.drawer_damping),
            box_mass=u(self.box_mass),
            ee_bias=tuple(float(x) for x in rng.normal(0.0, self.ee_bias_sigma, 3)),
            yaw_bias=float(rng.normal(0.0, self.yaw_bias_sigma)),
            joint_force_scale=u(self.joint_force_scale),
            obs_pos_sigma=self.obs_pos_sigma,
            obs_yaw_sigma=self.obs_yaw_sigma,
            obs_width_sigma=self.obs_width_sigma,
        )


# Table 3's "8 position iterations" are PhysX's; with Bullet's sequential-impulse solver and 8
# iterations a rod grasped near its end swings out of the fingers (and can drag the drawer shut).
# 40 halves the simulator's LiftAndDrop error on collected RodInDrawer data against 20 (mean
# deviation 5.4 vs 9.6 cm) for 15 % more time per rollout; the world uses 60 at a finer step.
MODEL_SOLVER_ITERATIONS = 40


def model_profile(task: str, rng: np.random.Generator | None = None) -> PhysicsProfile:
    """The simulator model's profile (appendix Table 3, adapted to pybullet)."""
    rng = rng or np.random.default_rng(0)
    dt = 2.5e-3 if task == "rod-in-box" else 5e-3
    mass = (ROD_NOMINAL_MASS, ROD_NOMINAL_MASS + 0.001)
    return PhysicsProfile(
        time_step=dt,
        solver_iterations=MODEL_SOLVER_ITERATIONS,
        contact_offset=1e-3,
        rod_mass=(float(rng.uniform(*mass)), float(rng.uniform(*mass))),
        rod_friction=(float(rng.uniform(0.50, 0.51)), float(rng.uniform(0.50, 0.51))),
        rod_restitution=(0.0, 0.0),
        rod_torsional_friction=1e-13,
        finger_friction=1.5,
        drawer_joint_friction=0.0,
        drawer_damping=1.0,
        # The model keeps the box fixed at its nominal pose, as the state does. A movable box made
        # each rollout depend on the ones before it (1e-5 m after a previous Pick: the box's contact
        # with the floor survives the clean reset), which breaks worker-count determinism.
        box_mass=0.0,
        ee_bias=(0.0, 0.0, 0.0),
        yaw_bias=0.0,
        joint_force_scale=1.0,
        obs_pos_sigma=0.0,
        obs_yaw_sigma=0.0,
        obs_width_sigma=0.0,
    )
