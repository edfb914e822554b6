"""The native vector env against K single envs in a SyncVectorEnv, and its Gymnasium/SB3 API."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import bo_ddp_gym  # noqa: F401
from bo_ddp_gym.envs.vector_env import TimedControlVectorEnv

CASES = {
    # the car starts 0.4 m below the divergence limit (± 0.5 m): envs that drive +x diverge mid-episode, the others do not
    "BODDP-Car-v0": {"noise": 0.05, "randomize_start": True, "horizon": 12, "start": [999_999.6, 0.0, 0.0, 0.0]},
    "BODDP-Quadcopter-v0": {"noise": 0.02, "randomize_start": True, "horizon": 10},
    "BODDP-CartPole-v0": {"noise": 0.05, "horizon": 9, "reward_shaping": "potential", "w_t_over_w_e": 3.0},
}


def random_actions(space, rng, K, steps):
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    width = high - low
    return [rng.uniform(low - 0.2 * width, high + 0.2 * width, (K, low.size)) for _ in range(steps)]


def compare_infos(a: dict, b: dict, keys=("state", "energy", "time", "distance", "u", "tau")):
    for key in keys:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-12, err_msg=key)
        np.testing.assert_array_equal(a["_" + key], b["_" + key], err_msg=key)
    for key in ("action_clipped", "step"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert ("diverged" in a) == ("diverged" in b)
    if "diverged" in a:
        np.testing.assert_array_equal(a["_diverged"], b["_diverged"])


@pytest.mark.parametrize("env_id", list(CASES))
def test_native_vector_env_equals_sync_vector_env_of_single_envs(env_id):
    K, steps = 8, 40
    kwargs = CASES[env_id]
    native = gym.make_vec(env_id, num_envs=K, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=K, vectorization_mode="sync", **kwargs)
    assert isinstance(native, TimedControlVectorEnv) and isinstance(native, gym.vector.VectorEnv)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    o1, i1 = native.reset(seed=123)
    o2, i2 = sync.reset(seed=123)
    np.testing.assert_array_equal(o1, o2)
    compare_infos(i1, i2)
    episodes, diverged = np.zeros(K, int), 0
    for a in random_actions(native.single_action_space, np.random.default_rng(7), K, steps):
        o1, r1, t1, u1, i1 = native.step(a)
        o2, r2, t2, u2, i2 = sync.step(a)
        assert o1.dtype == o2.dtype == np.float32
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(u1, u2)
        compare_infos(i1, i2)
        episodes += t1
        diverged += int(np.sum(i1.get("diverged", np.zeros(K, bool))))
    assert episodes.min() >= 3  # every env went through ≥ 3 episodes, so autoresets were compared too
    if env_id == "BODDP-Car-v0":
        assert 0 < diverged and not np.all(i1.get("_diverged", np.zeros(K, bool)))


def test_reset_options_mask_and_seeding_follow_sync_vector_env():
    native = gym.make_vec("BODDP-Car-v0", num_envs=3, vectorization_mode="vector_entry_point", randomize_start=True)
    sync = gym.make_vec("BODDP-Car-v0", num_envs=3, vectorization_mode="sync", randomize_start=True)
    for kwargs in ({"seed": [5, None, 9]}, {"options": {"target": [1.0, 1.0, 0.0, 0.0]}},
                   {"options": {"randomize_start": False}}):
        o1, _ = native.reset(**kwargs)
        o2, _ = sync.reset(**kwargs)
        np.testing.assert_array_equal(o1[[0, 2]], o2[[0, 2]])  # env 1 was seeded at random in both
    before, _ = native.reset(seed=1)
    after, info = native.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    assert not np.array_equal(after[1], before[1]) and info["_state"].tolist() == [False, True, False]


def test_same_step_autoreset_reports_final_observations():
    env = TimedControlVectorEnv(bo_ddp_gym.car_task(horizon=3), num_envs=2, autoreset_mode="SameStep")
    obs, _ = env.reset(seed=0)
    a = np.tile([0.1, 1.0, 0.05], (2, 1))
    for _ in range(2):
        obs, r, term, trunc, info = env.step(a)
        assert not term.any() and "final_obs" not in info
    obs, r, term, trunc, info = env.step(a)
    assert term.all() and info["_final_obs"].all()
    assert info["final_obs"][0][-1] == 0.0 and obs[0, -1] == 1.0  # the ended episode's last obs; then a new one
    assert np.all(info["final_info"]["step"] == 3) and np.all(info["step"] == 0)
    assert r[0] < -1000  # the terminal penalty is in the ending step's reward


def test_bad_actions_name_the_env_index():
    env = gym.make_vec("BODDP-Car-v0", num_envs=4, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    a = np.zeros((4, 3))
    a[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions must be finite \(env 2: actions\[2\]\)"):
        env.step(a)
    with pytest.raises(ValueError, match=r"actions must have shape \(4, 3\)"):
        env.step(np.zeros((3, 3)))
    with pytest.raises(TypeError, match="actions must be an array of real numbers"):
        env.step(np.zeros((4, 3)) + 0j)
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        TimedControlVectorEnv(bo_ddp_gym.car_task(), num_envs=0)


def test_exact_and_rk4_integrators_and_rendering():
    for integrator in ("exact", "rk4"):
        native = gym.make_vec("BODDP-Car-v0", num_envs=2, vectorization_mode="vector_entry_point", horizon=3,
                              integrator=integrator)
        sync = gym.make_vec("BODDP-Car-v0", num_envs=2, vectorization_mode="sync", horizon=3, integrator=integrator)
        native.reset(seed=0), sync.reset(seed=0)
        a = np.tile([0.3, 1.5, 0.08], (2, 1))
        np.testing.assert_allclose(native.step(a)[0], sync.step(a)[0], rtol=1e-6)
    env = gym.make_vec("BODDP-Car-v0", num_envs=3, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.tile([0.3, 1.5, 0.08], (3, 1)))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
