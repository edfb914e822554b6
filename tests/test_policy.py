"""BO-DDP as a policy: replay = −J, SB3's evaluate_policy, feedback and MPC under a perturbed plant."""
import gymnasium as gym
import numpy as np
import pytest

import bo_ddp_gym  # noqa: F401
from planners.policy import BODDPPolicy
from planners.rollouts import collect_demonstrations, rollout


@pytest.mark.parametrize("env_id,kwargs", [("BODDP-Car-v0", {"w_t_over_w_e": 1.0}),
                                           ("BODDP-Quadcopter-v0", {"w_t_over_w_e": 199.0, "horizon": 40})])
def test_open_loop_replay_returns_minus_planned_cost(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    policy = BODDPPolicy(env, mode="open_loop")
    traj = rollout(env, policy, seed=0)
    assert traj.episode_return == pytest.approx(-policy.plan.cost, rel=1e-9)
    low, high = env.action_space.low, env.action_space.high
    assert np.all(traj.actions >= low) and np.all(traj.actions <= high)
    assert np.all(traj.actions >= env.unwrapped._low) and np.all(traj.actions <= env.unwrapped._high)


def test_evaluate_policy_runs_on_the_planner():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = make_vec_env("BODDP-Car-v0", n_envs=1, env_kwargs={"horizon": 30})
    policy = BODDPPolicy(venv, mode="feedback")
    mean, std = evaluate_policy(policy, venv, n_eval_episodes=2, warn=False)
    assert np.isfinite(mean) and mean == pytest.approx(-policy.plan.cost, rel=1e-6)


def test_feedback_and_mpc_hold_the_target_under_noise_where_open_loop_drifts():
    errors = {}
    for mode in ("open_loop", "feedback", "mpc"):
        env = gym.make("BODDP-Car-v0", horizon=40, noise=0.05)
        policy = BODDPPolicy(env, mode=mode, mpc_max_iter=10)
        errs = [rollout(env, policy, seed=s).terminal_error for s in range(3)]
        errors[mode] = np.mean(errs)
        if mode == "mpc":
            assert len(policy.planning_times) >= 40
    assert errors["feedback"] < errors["open_loop"]
    assert errors["mpc"] < errors["open_loop"]


def test_mpc_replans_a_minimum_time_plan_without_the_interior_point_stages():
    env = gym.make("BODDP-Car-v0", horizon=30, w_t_over_w_e=float("inf"))
    policy = BODDPPolicy(env, mode="mpc", mpc_max_iter=5)
    env.reset(seed=0)
    a0 = policy.act()
    first = policy.plan
    assert first.stages  # w_e = 0: the first plan goes through the barrier stages
    env.step(a0)
    policy.act()
    replan = policy.plan
    assert replan is not first and replan.stages == [] and replan.iterations <= 5
    # the shifted plan is still optimal on the noiseless plant: a re-plan may only improve on it
    rest = first.cost - float(env.unwrapped.task.stage_cost(first.U[0], first.T[0]))
    assert replan.cost <= rest * (1 + 1e-12)


def test_demonstrations_dataset(tmp_path):
    env = gym.make("BODDP-Car-v0", horizon=20, randomize_start=True)
    path = tmp_path / "demos.npz"
    data = collect_demonstrations(env, BODDPPolicy(env, mode="feedback"), n_episodes=2, seed=3, path=str(path))
    loaded = np.load(path)
    assert loaded["observations"].shape == (40, 9) and loaded["actions"].shape == (40, 3)
    assert loaded["episode_starts"].sum() == 2 and loaded["returns"].shape == (2,)
    np.testing.assert_allclose(loaded["returns"], [data["rewards"][:20].sum(), data["rewards"][20:].sum()])
    assert loaded["returns"][0] != loaded["returns"][1]  # different randomized starts


def test_policy_rejects_bad_construction():
    with pytest.raises(ValueError, match="mode must be one of"):
        BODDPPolicy(gym.make("BODDP-Car-v0"), mode="closed")
    with pytest.raises(TypeError, match="needs a bo_ddp_gym environment"):
        BODDPPolicy(gym.make("Pendulum-v1"))
