"""The environments: Gymnasium/SB3 API conformance, reward = −J of eq. (9), bad inputs, rendering."""
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import bo_ddp_gym  # noqa: F401  (registers the envs)
from bo_ddp_gym.tasks import car_task, quadcopter_task
from bo_ddp_gym.wrappers import NormalizedAction, make_sb3_env

ENV_IDS = ["BODDP-Car-v0", "BODDP-Quadcopter-v0", "BODDP-CartPole-v0"]


def random_controls(env, rng, N):
    low, high = env.unwrapped._low, env.unwrapped._high
    return rng.uniform(low, high, (N, low.size))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_checkers_pass(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id).unwrapped
    gym_check_env(env, skip_render_check=True)
    gym_check_env(NormalizedAction(gym.make(env_id).unwrapped), skip_render_check=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 warns that the physical box is not symmetric: that is the point
        sb3_check_env(gym.make(env_id).unwrapped, warn=True)
    sb3_check_env(NormalizedAction(gym.make(env_id).unwrapped), warn=True)


def test_prefixed_id_and_unknown_id():
    env = gym.make("bo_ddp_gym:BODDP-Car-v0")
    assert env.unwrapped.task.w_f == 5000.0
    with pytest.raises(gym.error.Error, match="BODDP-Boat"):
        gym.make("BODDP-Boat-v0")


def independent_cost(X, U, T, w_e, w_t, w_f, target, u_ref):
    """Eq. (9) written out in the test, with rule (11) applied by hand."""
    J = 0.0
    for u, tau in zip(U, T):
        J += w_e * float((u - u_ref) @ (u - u_ref)) * tau + w_t * tau
    return J + w_f * float((X[-1] - target) @ (X[-1] - target))


@pytest.mark.parametrize("env_id,ratio", [("BODDP-Car-v0", 1.0), ("BODDP-Car-v0", np.inf),
                                          ("BODDP-Quadcopter-v0", 199.0), ("BODDP-CartPole-v0", 3.0)])
def test_return_is_minus_eq9_cost(env_id, ratio):
    env = gym.make(env_id, w_t_over_w_e=ratio)
    task = env.unwrapped.task
    rng = np.random.default_rng(0)
    U = random_controls(env, rng, task.horizon)
    U[::7, -1] = 0.5 * task.tau_min  # some steps fall under rule (11)
    obs, info = env.reset(seed=1)
    X, R, applied = [info["state"]], 0.0, []
    for k, a in enumerate(U):
        obs, r, term, trunc, info = env.step(a)
        R += r
        X.append(info["state"])
        applied.append(info["tau"])
        assert term == (k == task.horizon - 1) and not trunc
    T = np.where(U[:, -1] <= task.tau_min, 0.0, U[:, -1])
    np.testing.assert_array_equal(applied, T)
    X = np.array(X)
    np.testing.assert_allclose(X, env.unwrapped.flow.rollout(task.x_start, U[:, :-1], T), rtol=0, atol=1e-12)
    J = independent_cost(X, U[:, :-1], T, task.w_e, task.w_t, task.w_f, task.x_target, task.u_ref)
    assert R == pytest.approx(-J, rel=1e-12)
    assert info["time"] == pytest.approx(T.sum(), rel=1e-12)
    e = sum(float((u - task.u_ref) @ (u - task.u_ref)) * t for u, t in zip(U[:, :-1], T))
    assert info["energy"] == pytest.approx(e, rel=1e-12)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(U[0])


def test_quadcopter_energy_is_relative_to_hover():
    env = gym.make("BODDP-Quadcopter-v0")
    env.reset()
    u_hov = env.unwrapped.model.hover_speed
    _, r, *_ , info = env.step(np.array([u_hov] * 4 + [0.05]))
    assert info["energy"] == pytest.approx(0.0, abs=1e-9)
    assert r == pytest.approx(-env.unwrapped.task.w_t * 0.05)


def test_potential_shaping_changes_return_by_the_start_potential():
    rng = np.random.default_rng(2)
    plain, shaped = gym.make("BODDP-Car-v0"), gym.make("BODDP-Car-v0", reward_shaping="potential")
    U = random_controls(plain, rng, 100)
    returns = []
    for env in (plain, shaped):
        env.reset(seed=0)
        returns.append(sum(env.step(a)[1] for a in U))
    task = plain.unwrapped.task
    d0 = task.x_start - task.x_target
    assert returns[1] == pytest.approx(returns[0] + task.w_f * d0 @ d0, rel=1e-12)


def test_weights_and_options_through_make():
    env = gym.make("BODDP-Car-v0", w_e=2.0, w_t=0.5, w_f=100.0, horizon=20, tau_max=0.08, tau_min=0.001,
                   start=[0.1, 0, 0, 0], target=[1, 1, 0, 0])
    task = env.unwrapped.task
    assert (task.w_e, task.w_t, task.w_f, task.horizon, task.tau_max, task.tau_min) == (2.0, 0.5, 100.0, 20, 0.08, 0.001)
    obs, info = env.reset()
    np.testing.assert_allclose(info["state"], [0.1, 0, 0, 0])
    np.testing.assert_allclose(obs[4:8], np.array([0.1, 0, 0, 0]) - [1, 1, 0, 0], rtol=1e-6)
    assert obs[-1] == 1.0
    obs, info = env.reset(options={"state": [0.5, 0.5, 0.0, 0.0], "target": [2.0, 2.0, 0.0, 0.0]})
    np.testing.assert_allclose(obs[4:8], [-1.5, -1.5, 0, 0])
    assert env.unwrapped.action_space.high[-1] == np.float32(0.08)
    inf_env = gym.make("BODDP-Car-v0", w_t_over_w_e=np.inf)
    assert (inf_env.unwrapped.task.w_e, inf_env.unwrapped.task.w_t) == (0.0, 1.0)
    with pytest.raises(ValueError, match="either w_t_over_w_e or"):
        gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, w_e=1.0)


def test_seeded_randomized_starts_and_noise_are_deterministic():
    def run(seed):
        env = gym.make("BODDP-Car-v0", randomize_start=True, noise=0.05)
        obs, info = env.reset(seed=seed)
        xs = [info["state"]]
        for _ in range(10):
            xs.append(env.step(np.array([0.3, 1.0, 0.05]))[4]["state"])
        return np.array(xs)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    spread = car_task().start_spread
    assert np.all(np.abs(a[0] - car_task().x_start) <= spread)
    assert a[0, 3] == 0.0 and np.any(a[0, :3] != 0)
    env = gym.make("BODDP-Car-v0", noise=0.05)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.step(np.array([0.3, 1.0, 0.0]))[4]["state"], np.zeros(4))  # τ = 0: no noise


def test_exact_integrator_plays_a_different_plant():
    U = np.tile([0.5, 1.0, 0.1], (30, 1))
    states = {}
    for integ in ("taylor", "exact", "rk4"):
        env = gym.make("BODDP-Car-v0", integrator=integ)
        env.reset()
        for a in U:
            info = env.step(a)[4]
        states[integ] = info["state"]
    assert 0 < np.linalg.norm(states["taylor"] - states["exact"]) < 1e-2
    assert np.linalg.norm(states["rk4"] - states["exact"]) < np.linalg.norm(states["taylor"] - states["exact"])


def test_bad_actions_and_options():
    env = gym.make("BODDP-Car-v0").unwrapped
    env.reset()
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([np.nan, 0, 0.05]))
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0, np.inf, 0.05]))
    obs, r, term, trunc, info = env.step(np.array([5.0, -7.0, 0.3]))
    assert info["action_clipped"] and info["tau"] == pytest.approx(0.1)
    np.testing.assert_allclose(info["u"], [np.pi / 2, -2.0])
    obs, r, term, trunc, info = env.step(np.array([np.pi / 2, 2.0, 0.1], dtype=np.float32))
    assert not info["action_clipped"]  # the box's own float32 bounds are not "clipped"
    obs, r, term, trunc, info = env.step(np.array([0.0, 0.0, -0.2]))
    assert info["action_clipped"] and info["tau"] == 0.0
    with pytest.raises(ValueError, match=r"options\['state'\] must have shape \(4,\)"):
        env.reset(options={"state": [0, 0]})
    with pytest.raises(ValueError, match=r"options\['target'\] must be finite"):
        env.reset(options={"target": [0, 0, np.nan, 0]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start": [0, 0, 0, 0]})
    for kwargs, msg in [({"tau_max": -0.1}, "tau_max must be finite and > 0"), ({"integrator": "euler"}, "integrator"),
                        ({"w_e": np.nan}, "w_e must be finite"), ({"horizon": 0}, "horizon must be an integer >= 1"),
                        ({"noise": -1.0}, "noise must be finite and >= 0"), ({"start": [0, 0]}, r"x_start must have shape"),
                        ({"reward_shaping": "dense"}, "reward_shaping"), ({"tau_min": 0.2}, "tau_min must be < tau_max")]:
        with pytest.raises(ValueError, match=msg):
            gym.make("BODDP-Car-v0", **kwargs)
    with pytest.raises(ValueError, match="infeasible control bounds"):
        quadcopter_task(u_lower=[650.0] * 4, u_upper=[600.0] * 4)


def test_diverging_state_ends_episode_with_finite_penalty():
    env = gym.make("BODDP-Car-v0").unwrapped
    env.reset(options={"state": [0.0, 0.0, 0.0, 5e5]})
    obs, r, term, trunc, info = env.step(np.array([0.0, 2.0, 0.1]))
    assert not term
    env.reset(options={"state": [0.0, 9.99e5, 0.0, 1e4]})
    obs, r, term, trunc, info = env.step(np.array([0.0, 2.0, 0.1]))
    assert term and info["diverged"] and r == -1e6 and np.all(np.isfinite(obs))


def test_pickle_round_trip_continues_identically():
    env = gym.make("BODDP-Quadcopter-v0", noise=0.01).unwrapped
    env.reset(seed=5)
    env.step(np.array([630, 620, 630, 620, 0.05]))
    clone = pickle.loads(pickle.dumps(env))
    a = np.array([640, 610, 640, 610, 0.05])
    r1, r2 = env.step(a), clone.step(a)
    np.testing.assert_array_equal(r1[0], r2[0])
    assert r1[1] == r2[1]


def test_normalized_wrapper_maps_onto_physical_box():
    env = NormalizedAction(gym.make("BODDP-Quadcopter-v0"))
    env.reset()
    info = env.step(np.array([-1, 1, 0, 0.5, 1.0], dtype=np.float32))[4]
    np.testing.assert_allclose(info["u"], [600, 650, 625, 637.5])
    assert info["tau"] == pytest.approx(0.1)
    np.testing.assert_allclose(env.reverse_action(np.array([600, 650, 625, 637.5, 0.05])), [-1, 1, 0, 0.5, 0])
    sb3 = make_sb3_env("BODDP-Car-v0", horizon=5)
    sb3.reset(seed=0)
    for _ in range(5):
        *_, info = sb3.step(sb3.action_space.sample())
    assert "episode" in info and set(info["episode"]) >= {"r", "l", "energy", "time"}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_frames(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(15):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10 and np.any(frame != first)  # something is drawn and it moves
    env.close()


def test_a_mismatched_plant_changes_the_dynamics_not_the_task_and_the_planner_keeps_the_nominal_model():
    import gymnasium as gym

    from planners.policy import BODDPPolicy
    from planners.problem import quadcopter_problem
    from planners.solver import solve

    plan = solve(quadcopter_problem(199.0), warm_start=True)
    nominal = gym.make("BODDP-Quadcopter-v0")
    light = gym.make("BODDP-Quadcopter-v0", plant={"arm_length": 0.2025})
    for env in (nominal, light):
        env.reset(seed=0)
    R = {}
    for name, env in (("nominal", nominal), ("light", light)):
        total = 0.0
        for k in range(100):
            _, r, _, _, info = env.step(np.r_[plan.U[k], plan.T[k]])
            total += r
        R[name] = (total, info["state"])
    assert R["nominal"][0] == pytest.approx(-plan.cost, rel=1e-9)                  # the nominal plant is the plan's
    assert np.linalg.norm(R["light"][1] - R["nominal"][1]) > 1e-3                  # the mismatched one is not
    np.testing.assert_array_equal(light.unwrapped.task.u_ref, nominal.unwrapped.task.u_ref)   # same reward
    policy = BODDPPolicy(light, mode="feedback")
    assert policy.problem.flow.model.params == nominal.unwrapped.model.params      # plans on the nominal model
    assert light.unwrapped.flow.model.params.arm_length == 0.2025
    with pytest.raises(TypeError, match="unknown parameter"):
        gym.make("BODDP-Quadcopter-v0", plant={"weight": 1.0})
