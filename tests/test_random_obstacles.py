"""randomize_obstacles: a layout per episode, in the observation, used by the collision check, the vector env,
the planner policy (read back from the observation) and DAgger's labels."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import bo_ddp_gym  # noqa: F401
from bo_ddp_gym.envs.layouts import CLEAR_MARGIN, OBSTACLE_SPREAD, RADIUS_SCALE
from bo_ddp_gym.tasks import CAR_OBSTACLES, QUADCOPTER_OBSTACLES, Obstacle
from planners.policy import BODDPPolicy
from planners.problem import car_problem
from planners.solver import solve


def _car(**kw):
    return gym.make("BODDP-CarObstacles-v0", randomize_obstacles=True, **kw)


@pytest.mark.parametrize("env_id,nominal", [("BODDP-CarObstacles-v0", CAR_OBSTACLES),
                                            ("BODDP-QuadcopterObstacles-v0", QUADCOPTER_OBSTACLES)])
def test_each_episode_draws_a_layout_that_the_observation_carries(env_id, nominal):
    env = gym.make(env_id, randomize_obstacles=True, randomize_start=True)
    inner = env.unwrapped
    n, d = inner.task.n, len(nominal[0]) - 1
    assert env.observation_space.shape == (2 * n + 1 + len(nominal) * (d + 1),)
    layouts = []
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        obstacles = inner.obstacles
        layouts.append(obstacles)
        p = info["state"][list(obstacles[0].indices)]
        for j, (ob, spec) in enumerate(zip(obstacles, nominal)):
            assert np.all(np.abs(np.subtract(ob.center, spec[:d])) <= OBSTACLE_SPREAD)
            assert RADIUS_SCALE[0] * spec[d] <= ob.radius <= RADIUS_SCALE[1] * spec[d]
            for x in (info["state"], inner.x_target):   # start and target clear by the margin
                assert np.linalg.norm(x[list(ob.indices)] - ob.center) >= ob.radius + CLEAR_MARGIN
            entries = obs[2 * n + 1 + j * (d + 1):2 * n + 1 + (j + 1) * (d + 1)]
            np.testing.assert_allclose(entries, np.r_[np.subtract(ob.center, p), ob.radius], rtol=1e-6, atol=1e-7)
    assert len(set(layouts)) == len(layouts)            # a new layout every episode …
    env.reset(seed=3)
    assert inner.obstacles == layouts[3]                # … reproducible from the seed
    gym.make(env_id).reset(seed=0)                      # without the flag: the observation of old
    assert gym.make(env_id).observation_space.shape == (2 * n + 1,)


def test_the_collision_check_uses_the_episodes_layout_and_the_reset_option_sets_it():
    free = solve(car_problem(1.0))
    env = _car()
    p20 = free.X[20, :2]
    env.reset(seed=0, options={"obstacles": [(*p20, 0.05), (5.0, 5.0, 0.2)]})
    assert env.unwrapped.obstacles[0] == Obstacle(tuple(p20), 0.05, (0, 1))
    collided_at = None
    for k in range(100):
        _, reward, terminated, _, info = env.step(np.r_[free.U[k], free.T[k]])
        if info["collision"]:
            collided_at = k + 1
            assert terminated and reward < -1e4
            break
    assert collided_at is not None and collided_at <= 20
    env.reset(seed=0, options={"obstacles": [(5.0, -5.0, 0.2), (5.0, 5.0, 0.2)]})   # off the path: no collision
    collisions = [env.step(np.r_[free.U[k], free.T[k]])[4]["collision"] for k in range(100)]
    assert not any(collisions)


def test_bad_layouts_and_settings_are_clear_errors():
    env = _car()
    with pytest.raises(ValueError, match="2 obstacles"):
        env.reset(options={"obstacles": [(1.0, 1.0, 0.2)]})
    with pytest.raises(ValueError, match="start .* inside obstacle 0"):
        env.reset(options={"obstacles": [(0.0, 0.0, 0.2), (5.0, 5.0, 0.2)]})
    with pytest.raises(ValueError, match="needs randomize_obstacles=True"):
        gym.make("BODDP-CarObstacles-v0").reset(options={"obstacles": [(1.0, 1.0, 0.2), (5.0, 5.0, 0.2)]})
    with pytest.raises(ValueError, match="nominal layout"):
        gym.make("BODDP-Car-v0", randomize_obstacles=True)
    with pytest.raises(TypeError, match="randomize_obstacles"):
        gym.make("BODDP-CarObstacles-v0", randomize_obstacles="yes")


def test_the_native_vector_env_draws_the_layouts_of_k_single_envs():
    kw = dict(randomize_obstacles=True, randomize_start=True)
    vec = gym.make_vec("BODDP-CarObstacles-v0", num_envs=3, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("BODDP-CarObstacles-v0", num_envs=3, vectorization_mode="sync", **kw)
    a, _ = vec.reset(seed=11)
    b, _ = sync.reset(seed=11)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    collisions = 0
    for t in range(250):   # random actions: collisions, terminal steps and next-step autoresets with new layouts
        act = rng.uniform(vec.action_space.low, vec.action_space.high).astype(np.float32)
        ra, rb = vec.step(act), sync.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_allclose(ra[1], rb[1], rtol=1e-12)
        np.testing.assert_array_equal(ra[2], rb[2])
        np.testing.assert_array_equal(ra[4]["collision"], rb[4]["collision"])
        collisions += int(ra[4]["collision"].sum())
    slot = vec.unwrapped.boddp_slots()[1]
    assert slot.obstacles == sync.envs[1].unwrapped.obstacles
    np.testing.assert_array_equal(slot._obs(), sync.envs[1].unwrapped._obs())


def test_the_planner_policy_goes_around_each_episodes_obstacles_read_from_the_observation():
    env = _car(randomize_start=True)
    blind = BODDPPolicy(gym.make("BODDP-CarObstacles-v0", randomize_start=True), mode="feedback")
    reading = BODDPPolicy(_car(randomize_start=True), mode="feedback")   # another env: the observation alone
    hit_blind = 0
    for seed in range(3):
        for policy in (reading, blind):
            obs, _ = env.reset(seed=seed)
            if policy is blind:   # a policy that plans for the nominal layout, fed the nominal observation
                obs = obs[:2 * env.unwrapped.task.n + 1]
            done, collided, R = False, False, 0.0
            while not done:
                action, _ = policy.predict(obs)
                obs, r, terminated, truncated, info = env.step(action)
                if policy is blind:
                    obs = obs[:2 * env.unwrapped.task.n + 1]
                R += r
                collided |= info["collision"]
                done = terminated or truncated
            if policy is reading:
                assert not collided and R > -20.0, (seed, R)
            else:
                hit_blind += collided
    assert len(reading.planning_times) == 3   # one plan per episode: the decoded layout is the same at every step
    assert hit_blind >= 1                     # the layouts differ enough that ignoring them collides


def test_dagger_labels_plan_among_the_episodes_drawn_obstacles():
    from planners.rl.dagger import expert_label

    env = _car(randomize_start=True).unwrapped
    env.reset(seed=4)
    label, plan = expert_label(env, env.state, 0, env.x_target)
    assert plan.problem.task.obstacles == env.obstacles != env.task.obstacles
    assert np.all(env.layouts.clearances(plan.X[1:]) >= -1e-6)


def test_the_policy_keeps_its_obstacle_margin_and_can_start_inside_it():
    from planners.rollouts import rollout

    env = gym.make("BODDP-CarObstacles-v0")
    task = env.unwrapped.task

    def closest(states):
        return min(float(np.min(np.linalg.norm(states[1:, list(o.indices)] - np.array(o.center), axis=1) - o.radius))
                   for o in task.obstacles)

    plain = rollout(env, BODDPPolicy(env, mode="feedback"), seed=0)
    kept = rollout(env, BODDPPolicy(env, mode="feedback", obstacle_margin=0.05), seed=0)
    assert closest(plain.states) < 1e-3 and closest(kept.states) >= 0.05 - 1e-3
    assert -kept.episode_return > -plain.episode_return
    policy = BODDPPolicy(env, mode="feedback", obstacle_margin=0.05)
    ob = task.obstacles[0]
    near = np.r_[np.array(ob.center) + [ob.radius + 0.01, 0.0], 1.0, 0.5]   # 0.01 from the surface
    action = policy.action(near, 50)
    assert np.all(np.isfinite(action)) and policy.plan.violation <= 1e-6
    with pytest.raises(ValueError, match="obstacle_margin"):
        BODDPPolicy(env, obstacle_margin=-0.1)
