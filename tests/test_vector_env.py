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


# --- SB3 ----------------------------------------------------------------------------------------------
def test_make_sb3_vec_env_steps_like_a_dummy_vec_env_of_make_sb3_env():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

    from bo_ddp_gym.wrappers import make_sb3_env, make_sb3_vec_env

    kwargs = {"horizon": 7, "noise": 0.03, "randomize_start": True}
    native = make_sb3_vec_env("BODDP-Car-v0", 4, seed=11, **kwargs)
    dummy = DummyVecEnv([lambda: make_sb3_env("BODDP-Car-v0", **kwargs)] * 4)
    dummy.seed(11)
    assert isinstance(native, VecEnv) and native.num_envs == 4
    assert native.action_space == dummy.action_space and native.observation_space == dummy.observation_space
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(3)
    ends = 0
    for _ in range(20):
        a = rng.uniform(-1.1, 1.1, (4, 3)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        for a_, b_ in zip(i1, i2):
            assert a_["TimeLimit.truncated"] is False and b_["TimeLimit.truncated"] is False
            for key in ("energy", "time", "distance"):
                assert a_[key] == pytest.approx(b_[key], rel=1e-12)
            if "terminal_observation" in b_:
                np.testing.assert_array_equal(a_["terminal_observation"], b_["terminal_observation"])
                assert a_["episode"]["l"] == b_["episode"]["l"] == 7
                assert a_["episode"]["r"] == pytest.approx(b_["episode"]["r"], rel=1e-5)
                ends += 1
    assert ends == 8  # two episodes in each of the four envs


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_ppo_and_sac_learn_on_the_native_vector_env(algo, tmp_path):
    import torch
    from stable_baselines3 import PPO, SAC

    from bo_ddp_gym.wrappers import make_sb3_vec_env

    torch.set_num_threads(1)
    venv = make_sb3_vec_env("BODDP-Car-v0", 4, monitor_file=str(tmp_path / "m"), seed=0, horizon=10)
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
    else:
        model = SAC("MlpPolicy", venv, learning_starts=50, batch_size=32, seed=0, device="cpu")
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))   # SB3's default makes an empty /tmp/SB3-<date> per learn()
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=400)
    assert model.num_timesteps >= 400
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))  # it trained
    lines = (tmp_path / "m.monitor.csv").read_text().splitlines()[2:]
    assert len(lines) >= 30 and all(np.isfinite(float(line.split(",")[0])) for line in lines)


def test_the_planner_policy_acts_on_the_native_vector_env_and_through_sb3():
    from stable_baselines3.common.evaluation import evaluate_policy

    from bo_ddp_gym.wrappers import make_sb3_vec_env
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    raw = gym.make("BODDP-Car-v0", horizon=25)
    expected = rollout(raw, BODDPPolicy(raw, mode="feedback"), seed=0).episode_return
    native = gym.make_vec("BODDP-Car-v0", num_envs=3, vectorization_mode="vector_entry_point", horizon=25)
    policy = BODDPPolicy(native, mode="feedback")
    obs, _ = native.reset(seed=0)
    total = np.zeros(3)
    for _ in range(25):
        obs, r, term, trunc, _ = native.step(policy.predict(obs)[0])
        total += r
    np.testing.assert_allclose(total, expected, rtol=1e-9)
    venv = make_sb3_vec_env("BODDP-Car-v0", 3, horizon=25)
    returns, _ = evaluate_policy(BODDPPolicy(venv, mode="feedback"), venv, n_eval_episodes=6, warn=False,
                                 return_episode_rewards=True)
    np.testing.assert_allclose(returns, expected, rtol=1e-6)


@pytest.mark.parametrize("env_id", ["BODDP-Car-v0", "BODDP-Quadcopter-v0", "BODDP-CartPole-v0", "BODDP-Task-v0"])
def test_sb3_env_checker_accepts_the_single_envs(env_id):
    import warnings

    from stable_baselines3.common.env_checker import check_env

    from bo_ddp_gym.wrappers import make_sb3_env

    kwargs = {"model": bo_ddp_gym.Car()} if env_id == "BODDP-Task-v0" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3's checker reports problems as warnings: none may appear
        check_env(make_sb3_env(env_id, **kwargs), warn=True)
