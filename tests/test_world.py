"""The pybullet world: the reference plan works, terminations are met, the same seed gives the same episode."""

import numpy as np
import pytest

from planner import constants as C
from planner.reference_plan import run_reference_plan
from planner.skills import terminated
from planner.tasks import Task
from planner.world.world import Phase, PybulletWorld, WorldError


@pytest.fixture(scope="module")
def world():
    w = PybulletWorld(record=False)
    yield w
    w.close()


@pytest.mark.parametrize("task_name, need", [("rod-in-box", 18), ("rod-in-drawer", 16)])
def test_reference_plan_reaches_goal(world, task_name, need):
    task = Task(task_name)
    runs = [run_reference_plan(world, task, seed) for seed in range(20)]
    reached = sum(r.goal_reached for r in runs)
    assert reached >= need, f"{task_name}: goal reached in {reached}/20"
    for r in runs:
        if r.goal_reached:  # a success ran every skill of the plan to its termination
            assert [o.skill for o in r.outcomes] == list(task.skills)
            assert all(o.terminated for o in r.outcomes)


def test_terminated_skills_meet_their_conditions(world):
    # each skill of a successful plan ends where its parameters send the hand, with the effect it is
    # for, checked on the world's true state against the parameters (not through `terminated`)
    task = Task("rod-in-drawer")
    run = run_reference_plan(world, task, 3)
    assert run.goal_reached
    skills = [o.skill for o in run.outcomes]
    assert {"open-drawer", "pick", "lift-and-drop"} <= set(skills)
    for o in run.outcomes:
        assert o.terminated, o.skill
        s, a = o.info.true_state, o.params
        end = np.array([a[0], a[4], a[2]]) if o.skill == "open-drawer" else np.array(a[:3])
        assert np.linalg.norm(s.ee[:3] - end) < C.EPS_P, o.skill
        if o.skill == "open-drawer":
            assert s.drawer[1] <= C.DRAWER_OPEN_Y  # the pull really opened the drawer
        elif o.skill == "pick":  # closed on the rod: stopped by it, not shut on air
            assert C.ROD_WIDTH - 0.005 <= s.gripper_width <= C.ROD_WIDTH + C.GRIPPER_CLOSED_TOL
        else:
            assert s.gripper_width > C.W_OPEN  # released
    # a skill that is not over: the same pick's parameters moved 5 cm away are not met by the last pose
    pos, yaw = world.ctl.ee_pose()
    last = run.outcomes[-1]
    assert not terminated(last.skill, np.asarray(last.params) + np.array([0.05, 0, 0, 0]), pos, yaw,
                          world.ctl.gripper_width())


def test_same_seed_same_world_and_outcome():
    task = Task("rod-in-box")
    a, b = PybulletWorld(record=False), PybulletWorld(record=False)
    try:
        ra, rb = run_reference_plan(a, task, 11), run_reference_plan(b, task, 11)
        assert a.profile == b.profile
        np.testing.assert_array_equal(ra.final_true.vec, rb.final_true.vec)
        assert [o.terminated for o in ra.outcomes] == [o.terminated for o in rb.outcomes]
        for oa, ob in zip(ra.outcomes, rb.outcomes):
            np.testing.assert_array_equal(oa.params, ob.params)
        s12 = a.reset(task, 12)
        s11 = a.reset(task, 11)
        assert not np.allclose(s11.vec, s12.vec)
    finally:
        a.close()
        b.close()


def test_observed_state_is_noisy_but_close(world):
    task = Task("rod-in-drawer")
    obs = world.reset(task, 5)
    true = world.true_state()
    diff = np.abs(obs.vec - true.vec)
    assert diff[:3].max() > 0  # noise is there
    assert diff[[0, 1, 2, 4, 5, 6, 8, 9, 10, 13, 14, 15]].max() < 0.02  # a few mm
    assert true.drawer[1] == pytest.approx(C.DRAWER_FRONT_Y_CLOSED, abs=0.005)


def test_world_profile_differs_from_model_profile(world):
    from planner.world.profile import model_profile

    world.reset(Task("rod-in-box"), 1)
    wp, mp = world.profile, model_profile("rod-in-box")
    assert wp.time_step < mp.time_step and wp.solver_iterations > mp.solver_iterations
    assert wp.obs_pos_sigma > 0 and mp.obs_pos_sigma == 0
    r = world.ranges
    assert all(r.rod_mass[0] <= m <= r.rod_mass[1] for m in wp.rod_mass)
    assert all(r.rod_friction[0] <= f <= r.rod_friction[1] for f in wp.rod_friction)


def test_frames_are_recorded_at_25_hz():
    with PybulletWorld(record=True) as w:
        task = Task("rod-in-box")
        w.reset(task, 0)
        from planner.skills import generate

        obs = w.observe()
        params = generate(task, "pick", obs, np.random.default_rng(0), n=1)[0]
        _, info = w.execute("pick", params)
        ts = np.array([f.t for f in info.frames])
        # every 0.04 s of simulated time (4 control ticks of 10 ms), plus one frame at the skill's end
        np.testing.assert_allclose(np.diff(ts[:-1]), 1 / 25, rtol=0, atol=1e-9)
        assert 0 < ts[-1] - ts[-2] <= 1 / 25 + 1e-9
        assert len(ts) >= 10  # a pick lasts seconds, so this is a rate, not two samples
        assert {"ee", "rod0", "rod1", "panda_link0", "box"} <= set(info.frames[0].poses)
        assert len(info.frames[0].joint_positions) == 9


def test_seed_must_be_an_integer(world):
    with pytest.raises(ValueError):
        world.reset(Task("rod-in-box"), "3")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="profile_seed"):
        world.reset(Task("rod-in-box"), 3, profile_seed=1.5)  # type: ignore[arg-type]


def test_a_start_replayed_under_another_seeds_physics_profile(world):
    """profile_seed swaps the physics profile alone: the start and its observation noise stay the
    seed's, and the profile is the other seed's."""
    task = Task("rod-in-box")
    own = world.reset(task, 3, profile_seed=3)
    own_profile = world.profile
    same = world.reset(task, 3)
    assert world.profile == own_profile
    np.testing.assert_array_equal(own.vec, same.vec)
    world.reset(task, 8)
    other_profile = world.profile
    mixed = world.reset(task, 3, profile_seed=8)
    assert world.profile == other_profile != own_profile
    np.testing.assert_allclose(mixed.vec, own.vec, atol=0.01)  # the same rods, up to settling


def test_world_refuses_use_before_reset_and_after_close():

    world = PybulletWorld(record=False)
    assert world.phase is Phase.NOT_STARTED
    with pytest.raises(WorldError, match="not started"):
        world.execute("pick", np.array([0.5, 0.0, 0.0115, 0.0]))
    start = world.reset(Task("rod-in-box"), 3)
    assert world.phase is Phase.RUNNING and world.true_state().vec.shape == start.vec.shape
    world.close()
    assert world.phase is Phase.CLOSED
    for call in (lambda: world.execute("pick", np.array([0.5, 0.0, 0.0115, 0.0])), world.true_state,
                 world.goal_reached, world.observe, world.profile_dict, lambda: world.reset(Task("rod-in-box"), 3)):
        with pytest.raises(WorldError, match="closed"):
            call()
    world.close()  # closing twice is harmless


def test_a_recorded_frame_shows_the_world_the_true_state_reads():
    """The start frame and the frames of a skill put the hand, the rods and the drawer where the true
    state has them, on a clock that starts at the reset; a world that does not record keeps none."""
    from planner.skills import generate
    from planner.world.profile import WorldProfileRanges
    from planner.world.world import seed_rngs

    task = Task("rod-in-drawer")
    with PybulletWorld(record=True) as w:
        w.reset(task, 4)
        assert w.profile == WorldProfileRanges().draw(seed_rngs(4)[1])  # the seed's own physics stream
        (start,) = w.start_frames
        true = w.true_state()

        def agrees(frame, state):
            assert all(len(xyz) == 3 and len(q) == 4 and abs(np.linalg.norm(q) - 1) < 1e-6
                       for xyz, q in frame.poses.values())
            np.testing.assert_allclose(frame.poses["ee"][0], state.ee[:3], atol=1e-9)
            np.testing.assert_allclose(frame.poses["rod0"][0], state.rod(0)[:3], atol=1e-9)
            np.testing.assert_allclose(frame.poses["rod1"][0], state.rod(1)[:3], atol=1e-9)
            np.testing.assert_allclose(frame.poses["drawer"][0], state.drawer, atol=1e-9)
            # the Panda's first joint sits 0.333 m above its base (its kinematics' d1)
            base, link1 = frame.poses["panda_link0"][0], frame.poses["panda_link1"][0]
            assert link1[2] - base[2] == pytest.approx(0.333, abs=1e-6)
            assert frame.poses["chest"] == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))

        assert start.t == 0.0
        agrees(start, true)
        params = generate(task, "open-drawer", w.observe(), np.random.default_rng(0), n=1)[0]
        _, info = w.execute("open-drawer", params)
        assert info.t_start == 0.0 and info.t_end == pytest.approx(info.exec_time_s) and info.t_end > 1.0
        assert info.frames[-1].t == pytest.approx(info.t_end)
        assert 0.0 < info.wall_time_s < 120.0
        agrees(info.frames[-1], info.true_state)
    with PybulletWorld(record=False) as w:
        w.reset(task, 4)
        assert w.start_frames == []
