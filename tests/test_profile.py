"""The world's per-episode physics (the reality gap) and the simulator model's profile."""

import dataclasses

import numpy as np
import pytest

from planner.world.profile import MODEL_SOLVER_ITERATIONS, WorldProfileRanges, model_profile

RANGES = WorldProfileRanges()
DRAWN = ("drawer_joint_friction", "drawer_damping", "box_mass", "joint_force_scale")
PER_ROD = ("rod_mass", "rod_friction", "rod_restitution")


def test_each_episode_draws_every_uncertain_quantity_within_its_range_and_over_all_of_it():
    draws = [RANGES.draw(np.random.default_rng(seed)) for seed in range(400)]
    for name in DRAWN:
        lo, hi = getattr(RANGES, name)
        values = np.array([getattr(d, name) for d in draws])
        assert values.min() >= lo and values.max() <= hi, name
        assert values.min() < lo + 0.05 * (hi - lo) and values.max() > hi - 0.05 * (hi - lo), name
    for name in PER_ROD:  # each rod its own value
        lo, hi = getattr(RANGES, name)
        values = np.array([getattr(d, name) for d in draws])
        assert values.min() >= lo and values.max() <= hi, name
        assert np.mean(values[:, 0] != values[:, 1]) == 1.0, name
        assert values[:, 0].min() < lo + 0.05 * (hi - lo) and values[:, 1].max() > hi - 0.05 * (hi - lo), name
    ee = np.array([d.ee_bias for d in draws])
    assert np.allclose(ee.std(axis=0), RANGES.ee_bias_sigma, rtol=0.15) and np.allclose(ee.mean(axis=0), 0, atol=3e-4)
    assert ee.shape == (400, 3)  # x, y, z
    yaw = np.array([d.yaw_bias for d in draws])
    assert yaw.std() == pytest.approx(RANGES.yaw_bias_sigma, rel=0.15) and abs(yaw.mean()) < 0.002
    for d in draws:  # what is not uncertain is the same in every world
        assert (d.time_step, d.solver_iterations, d.finger_friction) == \
            (RANGES.time_step, RANGES.solver_iterations, RANGES.finger_friction)
        assert (d.obs_pos_sigma, d.obs_yaw_sigma, d.obs_width_sigma) == \
            (RANGES.obs_pos_sigma, RANGES.obs_yaw_sigma, RANGES.obs_width_sigma)
    assert RANGES.draw(np.random.default_rng(5)) == RANGES.draw(np.random.default_rng(5)) != draws[0]


@pytest.mark.parametrize("task, dt", [("rod-in-box", 2.5e-3), ("rod-in-drawer", 5e-3)])
def test_the_model_profile_is_noise_free_with_a_fixed_box(task, dt):
    m = model_profile(task)
    assert m == model_profile(task, np.random.default_rng(0))
    assert (m.time_step, m.solver_iterations, m.box_mass) == (dt, MODEL_SOLVER_ITERATIONS, 0.0)
    assert m.ee_bias == (0.0, 0.0, 0.0) and m.yaw_bias == 0.0 and m.joint_force_scale == 1.0
    assert (m.obs_pos_sigma, m.obs_yaw_sigma, m.obs_width_sigma) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("change, words", [
    ({"time_step": 0.0}, "time_step"), ({"time_step": 0.021}, "time_step"), ({"solver_iterations": 0}, "solver"),
    ({"rod_mass": (0.05, 0.0)}, "rod masses"), ({"box_mass": -0.1}, "box mass"),
])
def test_a_profile_outside_what_the_simulation_can_run_is_refused(change, words):
    base = model_profile("rod-in-box")
    with pytest.raises(ValueError, match=words):
        dataclasses.replace(base, **change)
    bounds = dataclasses.replace(base, time_step=0.02, box_mass=0.0, solver_iterations=1)  # the bounds themselves
    assert (bounds.time_step, bounds.box_mass, bounds.solver_iterations) == (0.02, 0.0, 1)
