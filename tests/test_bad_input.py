"""Bad input gets a clear error naming the argument (issue 12.4); a property test over env inputs."""
import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bo_ddp_gym  # noqa: F401
from bo_ddp_gym import car_task
from planners import car_problem, solve


@pytest.mark.parametrize("kwargs, error, message", [
    ({"noise": [0.1, 0.2]}, ValueError, r"noise must be a scalar or have shape \(4,\)"),
    ({"noise": "loud"}, TypeError, "noise must be a real number"),
    ({"randomize_start": "no"}, TypeError, "randomize_start must be True or False, got 'no'"),
    ({"start": [0, 0, 0, 1e39]}, ValueError, r"start must lie within ±1e\+06 .* start\[3\] = 1e\+39"),
])
def test_env_construction_rejects(kwargs, error, message):
    with pytest.raises(error, match=message):
        gym.make("BODDP-Car-v0", **kwargs)


def test_env_step_and_reset_reject():
    env = gym.make("BODDP-Car-v0")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="action must be an array of real numbers, got dtype complex128"):
        env.step(np.array([0.1, 0.2, 0.05]) + 0j)
    with pytest.raises(TypeError, match="action must be an array of real numbers, got dtype <U"):
        env.step(["0.1", "0.2", "0.05"])
    with pytest.raises(TypeError, match="options must be a dict or None, got list"):
        env.reset(options=[1])
    with pytest.raises(TypeError, match=r"options\['randomize_start'\] must be True or False"):
        env.reset(options={"randomize_start": "yes"})
    with pytest.raises(ValueError, match=r"options\['state'\] must lie within ±1e\+06"):
        env.reset(options={"state": [0, 0, 0, 1e39]})


@pytest.mark.parametrize("options, message", [
    ({"max_iter": 0}, "max_iter must be an integer >= 1, got 0"),
    ({"max_iter": 2.5}, "max_iter must be an integer >= 1, got 2.5"),
    ({"mu_init": -1.0}, "mu_init must be a finite number >= 0, got -1.0"),
    ({"mu_init": math.nan}, "mu_init must be a finite number >= 0, got nan"),
    ({"tol_fun": math.nan}, "tol_fun must be a finite number >= 0, got nan"),
    ({"tol_grad": math.inf}, "tol_grad must be a finite number >= 0, got inf"),
    ({"mu_factor": 1.0}, "mu_factor must be > 1"),
    ({"alphas": ()}, "alphas must be a non-empty sequence"),
    ({"regularization": "strong"}, "regularization must be one of"),
])
def test_solver_options_are_validated(options, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        solve(car_problem(horizon=5), **options)


def test_solve_names_what_it_was_given():
    with pytest.raises(TypeError, match=r"solve takes a planners.Problem, got Task \(a Task: use Problem.from_task"):
        solve(car_task())
    with pytest.raises(TypeError, match=r"unknown solver option\(s\) \['maxiter'\]"):
        solve(car_problem(horizon=5), maxiter=3)
    with pytest.raises(ValueError, match=r"does not give a finite trajectory .* from step 1 on") as err:
        solve(car_problem(x_start=[0, 0, 0, 1e200]))
    assert len(str(err.value)) < 300  # no dump of a 101-row array


# --- property test: every env call either raises a clear error or returns a valid step ------------------
finite = st.floats(-1e3, 1e3, allow_nan=False)
anything = st.one_of(finite, st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
actions = st.one_of(
    st.lists(anything, min_size=3, max_size=3),
    st.lists(anything, min_size=0, max_size=6),
    st.lists(finite, min_size=3, max_size=3).map(np.array),
    st.lists(finite, min_size=3, max_size=3).map(lambda v: np.array(v, dtype=np.float32)),
    st.lists(finite, min_size=3, max_size=3).map(lambda v: np.array(v) + 1j),
    st.lists(st.text(max_size=3), min_size=3, max_size=3),
    st.just(None), st.just("go"), st.just(np.zeros((3, 1))), st.just(np.zeros((1, 3))),
)
wide = st.one_of(st.floats(-1e7, 1e7), st.sampled_from([math.nan, math.inf, -math.inf, 1e39, 1e300]))
states = st.one_of(st.none(), st.lists(wide, min_size=4, max_size=4), st.lists(finite, min_size=0, max_size=6))
reset_options = st.one_of(st.none(), st.fixed_dictionaries({}, optional={
    "state": states, "target": states, "randomize_start": st.one_of(st.booleans(), st.just("no"))}),
    st.just([1, 2]), st.just("state"), st.dictionaries(st.sampled_from(["speed", "seed"]), finite, min_size=1))


def _valid_step(env, obs, reward=0.0):
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert isinstance(float(reward), float) and math.isfinite(float(reward))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(options=reset_options, seed=st.one_of(st.none(), st.integers(0, 2**31)), steps=st.lists(actions, max_size=8))
def test_env_step_and_reset_either_raise_clearly_or_return_a_valid_transition(options, seed, steps):
    env = _ENV
    try:
        obs, info = env.reset(seed=seed, options=options)
    except (ValueError, TypeError) as err:
        assert str(err)
        return
    _valid_step(env, obs)
    for action in steps:
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except (ValueError, TypeError) as err:
            assert str(err)
            continue
        _valid_step(env, obs, reward)
        assert isinstance(terminated, bool) and truncated is False
        if terminated:
            break


_ENV = gym.make("BODDP-Car-v0", horizon=5)
