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
    obs, _ = env.reset(seed=0)
    a0, _ = policy.predict(obs)
    first = policy.plan
    assert first.stages  # w_e = 0: the first plan goes through the barrier stages
    obs, *_ = env.step(a0)
    policy.predict(obs)
    replan = policy.plan
    assert replan is not first and replan.stages == [] and replan.iterations <= 5
    # the shifted plan is still optimal on the noiseless plant: a re-plan may only improve on it
    rest = first.cost - float(env.unwrapped.task.stage_cost(first.U[0], first.T[0]))
    assert replan.cost <= rest * (1 + 1e-12)


def test_an_mpc_replan_starts_from_the_shifted_plan_rolled_out_closed_loop():
    """Under process noise the quadcopter leaves its plan; replaying the shifted controls open loop from
    the perturbed state then starts a re-plan from a tumbling rollout, which 10 iterations did not repair
    (σ = 0.03, noise seed 70009: episode J 7.8e5 against the plan's 1,680). Rolled out closed loop with
    the plan's gains, the start is near the plan and the episode ends near its J (measured 1,816)."""
    env = gym.make("BODDP-Quadcopter-v0", w_t_over_w_e=199.0, noise=0.03)
    policy = BODDPPolicy(env, mode="mpc", mpc_max_iter=10)
    traj = rollout(env, policy, seed=70009)
    J_plan = policy._initial_plans[next(iter(policy._initial_plans))].cost
    assert -traj.episode_return < 1.3 * J_plan


def test_mpc_check_replaces_a_replan_trapped_by_its_warm_start(trapped_car_case):
    """mpc_check (planners.warmcheck.WarmCheck): a warm MPC re-plan from a state where the shifted plan's
    warm start is trapped (car, w_t/w_e = ∞, tests/data/car_inf_trapped_label.npz) keeps a plan ~16× the
    cold solve's J unguarded; guarded, the re-plan is checked, the cold plan replaces it, and its planning
    time (one entry per re-plan) includes the cold solve. A re-plan from the cold plan's own next state is
    not checked again."""
    from planners.policy import _Slot
    from planners.rl.dagger import expert_label
    from planners.warmcheck import WarmCheck

    env, previous, x, k, target, _ = trapped_car_case
    cold, _ = expert_label(env, x, k, target)
    J = {}
    for check in (None, WarmCheck()):
        policy = BODDPPolicy(env, mode="mpc", mpc_check=check)
        policy._slots[0] = _Slot(previous, k - 1, k - 1, env.task.obstacles)   # the trapping plan, one step old
        action = policy.action(x, k, target)
        J[check is None] = policy.plan.cost
        assert len(policy.planning_times) == 1
    assert J[True] > 5 * cold.J and policy.checked_replans == 1 and policy.replaced_replans == 1
    assert J[False] == pytest.approx(cold.J, rel=1e-9)
    np.testing.assert_allclose(action, cold.action, rtol=1e-9, atol=1e-12)
    plan = policy.plan
    policy.action(plan.X[1], k + 1, target)   # on the cold plan: the check does not fire
    assert policy.checked_replans == 1 and len(policy.planning_times) == 2
    assert policy.plan.cost == pytest.approx(plan.cost - float(env.task.stage_cost(plan.U[0], plan.T[0])), rel=1e-3)
    with pytest.raises(TypeError, match="mpc_check must be a WarmCheck or None, got 0.1"):
        BODDPPolicy(env, mode="mpc", mpc_check=0.1)
    for kw in ({"mode": "feedback"}, {"mode": "mpc", "real_time": True}):
        with pytest.raises(ValueError, match="mpc_check needs mode='mpc' with real_time=False"):
            BODDPPolicy(env, mpc_check=WarmCheck(), **kw)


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


# --- the policy behind wrappers, in batches and on the observation it is handed (issue 12.1) -------------
def _return_from_float64_state(env, policy, seed):
    """The episode return when the policy is fed the env's exact float64 state (policy.action)."""
    _, info = env.reset(seed=seed)
    total, done, k = 0.0, False, 0
    while not done:
        _, reward, terminated, truncated, info = env.step(policy.action(info["state"], k))
        total, k, done = total + reward, k + 1, terminated or truncated
    return total


@pytest.mark.parametrize("mode", ["open_loop", "feedback"])
def test_policy_acts_in_the_normalized_action_space_of_make_sb3_env(mode):
    from bo_ddp_gym.wrappers import make_sb3_env

    raw = gym.make("BODDP-Car-v0")
    expected = rollout(raw, BODDPPolicy(raw, mode=mode), seed=0).episode_return
    wrapped = make_sb3_env("BODDP-Car-v0")
    traj = rollout(wrapped, BODDPPolicy(wrapped, mode=mode), seed=0)
    assert traj.episode_return == pytest.approx(expected, rel=1e-9, abs=0)
    assert np.all(np.abs(traj.actions) <= 1.0) and wrapped.action_space.contains(traj.actions[0].astype(np.float32))
    assert not any(info["action_clipped"] for info in traj.infos)


def test_policy_inverts_gymnasium_rescale_action_and_refuses_an_unknown_action_wrapper():
    raw = gym.make("BODDP-Car-v0", horizon=30)
    expected = rollout(raw, BODDPPolicy(raw, mode="open_loop"), seed=0).episode_return
    rescaled = gym.wrappers.RescaleAction(gym.make("BODDP-Car-v0", horizon=30), -2.0, 2.0)
    got = rollout(rescaled, BODDPPolicy(rescaled, mode="open_loop"), seed=0).episode_return
    assert got == pytest.approx(expected, rel=1e-6)  # RescaleAction computes in float32

    class Halve(gym.ActionWrapper):
        def action(self, action):
            return 0.5 * np.asarray(action)

    with pytest.raises(TypeError, match="Halve"):
        BODDPPolicy(Halve(gym.make("BODDP-Car-v0")))


def test_a_batch_of_observations_gets_one_action_per_row_each_from_its_own_plan():
    env = gym.make("BODDP-Car-v0", horizon=30, randomize_start=True)
    policy = BODDPPolicy(env, mode="feedback")
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    actions, _ = policy.predict(obs)
    assert actions.shape == (4, 3)
    for i in range(4):  # each row is what a fresh policy does with that observation alone
        single, _ = BODDPPolicy(env, mode="feedback").predict(obs[i])
        np.testing.assert_allclose(actions[i], single, rtol=1e-12)
    assert len({tuple(a) for a in actions}) == 4
    with pytest.raises(ValueError, match="observation must have shape"):
        policy.predict(np.zeros((4, 8), dtype=np.float32))


def test_a_policy_built_on_one_env_acts_on_another_envs_observations():
    env_a = gym.make("BODDP-Car-v0", noise=0.02)
    env_b = gym.make("BODDP-Car-v0", noise=0.02)
    policy = BODDPPolicy(env_a, mode="feedback")
    env_a.reset(seed=5)  # A sits at another state the whole time
    on_b = rollout(env_b, policy, seed=0).episode_return
    own = rollout(env_b, BODDPPolicy(env_b, mode="feedback", exact_state=False), seed=0).episode_return
    assert on_b == pytest.approx(own, rel=1e-12)
    assert on_b > -100  # the planner's return under this noise, not the −1e6 of acting on A's state


@pytest.mark.parametrize("vec", ["dummy", "subproc"])
def test_evaluate_policy_on_a_vector_env_of_two_wrapped_envs(vec):
    from functools import partial

    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from bo_ddp_gym.wrappers import make_sb3_env

    raw = gym.make("BODDP-Car-v0", horizon=30)
    expected = rollout(raw, BODDPPolicy(raw, mode="feedback"), seed=0).episode_return
    fns = [partial(make_sb3_env, "BODDP-Car-v0", horizon=30)] * 2
    venv = DummyVecEnv(fns) if vec == "dummy" else SubprocVecEnv(fns)
    try:
        policy = BODDPPolicy(venv, mode="feedback")
        returns, lengths = evaluate_policy(policy, venv, n_eval_episodes=4, warn=False, return_episode_rewards=True)
    finally:
        venv.close()
    assert lengths == [30] * 4
    np.testing.assert_allclose(returns, expected, rtol=1e-6)  # Monitor rounds returns to 6 decimals


@pytest.mark.parametrize("env_id,kwargs", [("BODDP-Car-v0", {}), ("BODDP-Quadcopter-v0", {"horizon": 40})])
@pytest.mark.parametrize("mode", ["feedback", "mpc"])
def test_acting_on_the_float32_observation_equals_acting_on_the_float64_state(env_id, kwargs, mode):
    env = gym.make(env_id, noise=0.02, randomize_start=True, **kwargs)
    from_obs = rollout(env, BODDPPolicy(env, mode=mode), seed=1).episode_return
    from_state = _return_from_float64_state(env, BODDPPolicy(env, mode=mode), seed=1)
    assert from_obs == pytest.approx(from_state, rel=1e-6)
