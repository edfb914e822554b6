"""Batching, backends, caching and input validation of the flows."""
import os
import subprocess
import sys

import numpy as np
import pytest

from bo_ddp_gym import ExactFlow, RK4Flow, TaylorFlow
from bo_ddp_gym.integrators import build
from bo_ddp_gym.models import Car, CartPole

from conftest import random_point


@pytest.mark.parametrize("name", ["car", "cartpole", "quadcopter"])
def test_batched_equals_single_point(flow_cache, name):
    flow = flow_cache(name)
    rng = np.random.default_rng(7)
    pts = [random_point(flow.model, rng) for _ in range(6)]
    X = np.array([p[0] for p in pts])
    U = np.array([p[1] for p in pts])
    tau = rng.uniform(0, 0.1, 6)
    F, Fz, Fzz = flow.derivatives(X, U, tau)
    step = flow.step(X, U, tau)
    for k in range(6):
        f1, fz1, fzz1 = flow.derivatives(X[k], U[k], tau[k])
        np.testing.assert_array_equal(F[k], f1)
        np.testing.assert_array_equal(Fz[k], fz1)
        np.testing.assert_array_equal(Fzz[k], fzz1)
        np.testing.assert_array_equal(step[k], flow.step(X[k], U[k], tau[k]))
    assert F.shape == (6, flow.n) and Fz.shape == (6, flow.n, flow.nz) and Fzz.shape == (6, flow.n, flow.nz, flow.nz)


@pytest.mark.parametrize("name", ["car", "cartpole", "quadcopter"])
def test_compiled_kernel_matches_numpy_reference(flow_cache, name):
    fast, ref = flow_cache(name, 4, "auto"), flow_cache(name, 4, "numpy")
    if fast.backend != "c":
        pytest.skip("no C compiler")
    rng = np.random.default_rng(8)
    pts = [random_point(fast.model, rng) for _ in range(10)]
    X, U = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    tau = rng.uniform(0, 0.1, 10)
    for a, b in zip(fast.derivatives(X, U, tau), ref.derivatives(X, U, tau)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))
    np.testing.assert_allclose(fast.step(X, U, tau), ref.step(X, U, tau), rtol=1e-13, atol=1e-13)
    X0 = X[0]
    np.testing.assert_allclose(fast.rollout(X0, U, tau), ref.rollout(X0, U, tau), rtol=1e-12, atol=1e-12)


def test_rollout_equals_repeated_steps(flow_cache):
    flow = flow_cache("quadcopter")
    rng = np.random.default_rng(9)
    U = rng.uniform(600, 650, (20, 4))
    T = rng.uniform(0, 0.1, 20)
    X = flow.rollout(flow.model.x_start, U, T)
    x = flow.model.x_start
    for k in range(20):
        x = flow.step(x, U[k], T[k])
        np.testing.assert_array_equal(X[k + 1], x)


def test_cache_miss_and_hit_give_identical_arrays(tmp_path, monkeypatch):
    monkeypatch.setenv("BODDP_CACHE_DIR", str(tmp_path))
    build.clear_loaded()
    model = CartPole(mass_pole=0.2)
    miss = TaylorFlow(model, order=3)
    assert miss.built_now
    files = sorted(p.suffix for p in tmp_path.iterdir())
    assert ".py" in files and ".c" in files
    x, u = np.array([0.1, 2.0, -0.3, 0.5]), np.array([3.0])
    a = miss.derivatives(x, u, 0.07)
    build.clear_loaded()
    hit = TaylorFlow(model, order=3)
    assert not hit.built_now
    for p, q in zip(a, hit.derivatives(x, u, 0.07)):
        np.testing.assert_array_equal(p, q)
    # a fresh process loads from the cache without generating anything
    code = ("import os, numpy as np; from bo_ddp_gym import TaylorFlow; from bo_ddp_gym.models import CartPole;"
            "f = TaylorFlow(CartPole(mass_pole=0.2), order=3); assert not f.built_now;"
            "print(repr(f.step(np.array([0.1, 2.0, -0.3, 0.5]), np.array([3.0]), 0.07).tolist()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ),
                         check=True).stdout
    assert eval(out) == hit.step(x, u, 0.07).tolist()
    build.clear_loaded()


@pytest.mark.parametrize("flow_type", ["taylor", "rk4", "exact"])
def test_bad_inputs_raise_value_error(flow_cache, flow_type):
    model = Car()
    flow = {"taylor": flow_cache("car"), "rk4": RK4Flow(model), "exact": ExactFlow(model)}[flow_type]
    x, u = np.zeros(4), np.zeros(2)
    with pytest.raises(ValueError, match=r"tau must be >= 0, got -0.01"):
        flow.step(x, u, -0.01)
    with pytest.raises(ValueError, match=r"x must be finite, got nan"):
        flow.step(np.array([0, np.nan, 0, 0]), u, 0.05)
    with pytest.raises(ValueError, match=r"u must be finite, got inf"):
        flow.step(x, np.array([np.inf, 0]), 0.05)
    with pytest.raises(ValueError, match=r"tau must be finite"):
        flow.step(x, u, np.nan)
    with pytest.raises(ValueError, match=r"x must have shape \(4,\) or \(K, 4\), got \(3,\)"):
        flow.step(np.zeros(3), u, 0.05)
    with pytest.raises(ValueError, match=r"u must have shape \(2,\)"):
        flow.step(x, np.zeros(3), 0.05)
    with pytest.raises(ValueError, match=r"tau must have shape \(5,\)"):
        flow.step(np.zeros((5, 4)), np.zeros((5, 2)), 0.05)
    with pytest.raises(ValueError, match=r"T must be >= 0"):
        flow.rollout(x, np.zeros((3, 2)), np.array([0.1, -0.1, 0.1]))
    with pytest.raises(ValueError, match=r"U must have shape \(N, 2\)"):
        flow.rollout(x, np.zeros((3, 1)), np.zeros(3))
    np.testing.assert_array_equal(flow.step(np.array([1.0, 2, 3, 4]), np.array([1.0, 1]), 0.0), [1, 2, 3, 4])


def test_taylor_flow_rejects_bad_construction():
    with pytest.raises(ValueError, match=r"order must be an integer in 1\.\.8, got 0"):
        TaylorFlow(Car(), order=0)
    with pytest.raises(ValueError, match="backend must be one of"):
        TaylorFlow(Car(), backend="gpu")


def test_exact_flow_agrees_with_high_order_taylor_for_small_steps(flow_cache):
    model = Car()
    x, u = np.array([0.0, 0.0, 0.3, 1.0]), np.array([0.5, 1.0])
    np.testing.assert_allclose(ExactFlow(model).step(x, u, 0.01), flow_cache("car", 4).step(x, u, 0.01), atol=1e-10)


def test_without_a_compiler_everything_falls_back_to_numpy(tmp_path, monkeypatch):
    from planners.problem import Problem
    from planners.solver import solve
    from bo_ddp_gym.tasks import car_task

    monkeypatch.setenv("BODDP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    build.clear_loaded()
    with pytest.warns(RuntimeWarning, match="compiled kernel unavailable"):
        flow = TaylorFlow(Car(), order=4)
    assert flow.backend == "numpy" and flow.forward_pass(None, None, None, None, None, None, 1, 0, 0, 0, 0, 0) is None
    with pytest.raises(RuntimeError, match="backend='c' requested"):
        TaylorFlow(Car(), order=4, backend="c")
    res = solve(Problem(car_task(1.0, horizon=15), flow), max_iter=20)
    assert np.isfinite(res.cost) and res.iterations > 1
    build.clear_loaded()


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_control_features_chain_rule_matches_differentiating_in_u(flow_cache, backend):
    """The quadcopter's code is generated in w = u² and carried back to u by the chain rule; it must
    agree with code differentiated in u directly, at every batch size around the vector width."""
    from bo_ddp_gym.models import Quadcopter

    fast = flow_cache("quadcopter", 4, backend)
    plain = TaylorFlow(Quadcopter(), 4, backend=backend, control_features=False)
    assert fast._code.stem != plain._code.stem
    rng = np.random.default_rng(11)
    for K in (1, 3, 4, 5, 9):
        pts = [random_point(fast.model, rng) for _ in range(K)]
        X, U = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        tau = rng.uniform(0, 0.1, K)
        for a, b in zip(fast.derivatives(X, U, tau), plain.derivatives(X, U, tau)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))
        np.testing.assert_allclose(fast.step(X, U, tau), plain.step(X, U, tau), rtol=1e-14, atol=1e-14)
        Fzz = fast.derivatives(X, U, tau)[2]
        np.testing.assert_array_equal(Fzz, np.swapaxes(Fzz, -1, -2))


def test_models_without_control_features_ignore_the_flag(flow_cache):
    car = flow_cache("car")
    other = TaylorFlow(Car(), 4, control_features=False)
    assert other._code.stem == car._code.stem
