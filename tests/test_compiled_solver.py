"""The compiled backward/forward passes and box QP against the numpy references."""
import numpy as np
import pytest

from planners.backward import backward_pass
from planners.boxqp import box_qp
from planners.forward import forward_pass
from planners.kernels import backward_pass_nb, box_qp_nb
from planners.problem import car_problem, quadcopter_problem
from planners.solver import solve


def pass_inputs(problem, rng):
    task = problem.task
    # a realistic nominal: a few iterations in, with some steps at τ = 0 and some controls at bounds
    start = solve(problem, max_iter=8, backend="numpy", warm_start=problem.task.model.name == "quadcopter", tau_starts=())
    U = np.clip(start.U + rng.normal(size=start.U.shape) * 0.1 * (task.u_upper - task.u_lower), task.u_lower,
                task.u_upper)
    T = start.T.copy()
    T[::5] = 0.0
    X = problem.flow.rollout(task.x_start, U, T)
    _, Fz, Fzz = problem.flow.derivatives(X[:-1], U, T)
    lz, lzz = problem.stage_derivatives(U, T)
    Vx, Vxx = problem.terminal_derivatives(X[-1])
    tlo, thi = np.maximum(T - task.tau_trust, 0), np.minimum(T + task.tau_trust, task.tau_max)
    lower = np.concatenate([task.u_lower - U, (tlo - T)[:, None]], 1)
    upper = np.concatenate([task.u_upper - U, (thi - T)[:, None]], 1)
    return X, U, T, Fz, Fzz, lz, lzz, Vx, Vxx, lower, upper, tlo, thi


@pytest.mark.parametrize("make", [lambda: car_problem(1.0, horizon=30), lambda: quadcopter_problem(199.0, horizon=30)])
@pytest.mark.parametrize("second_order", [True, False])
@pytest.mark.parametrize("scaled", [False, True])
def test_compiled_backward_pass_matches_reference(make, second_order, scaled):
    problem = make()
    reg = np.ones(problem.m + 1)
    rng = np.random.default_rng(0)
    X, U, T, Fz, Fzz, lz, lzz, Vx, Vxx, lower, upper, *_ = pass_inputs(problem, rng)
    compared = 0
    for mu in (1e-2, 1.0, 100.0, 1e4, 1e6, 1e8):
        ref = backward_pass(Fz, Fzz, lz, lzz, Vx, Vxx, lower, upper, mu, second_order, reg, scaled)
        ok, k, K, dV, qp, failed, Vx_all = backward_pass_nb(Fz, Fzz, lz, lzz, Vx, Vxx, lower, upper, mu, second_order,
                                                            reg, scaled)
        # a borderline free block may fail one Cholesky and not the other; a clear success must agree
        if ref.ok:
            assert ok
            compared += 1
            np.testing.assert_allclose(k, ref.k, rtol=1e-8, atol=1e-10)
            np.testing.assert_allclose(K, ref.K, rtol=1e-8, atol=1e-8 * np.abs(ref.K).max())
            np.testing.assert_allclose(dV, ref.dV, rtol=1e-8)
            np.testing.assert_allclose(Vx_all, ref.Vx, rtol=1e-8, atol=1e-8 * np.abs(ref.Vx).max())
    assert compared >= 2  # several regularization levels compared


@pytest.mark.parametrize("make", [lambda: car_problem(1.0, horizon=30), lambda: quadcopter_problem(199.0, horizon=30)])
def test_compiled_forward_pass_matches_reference(make):
    problem = make()
    task = problem.task
    rng = np.random.default_rng(1)
    X, U, T, *_, tlo, thi = pass_inputs(problem, rng)
    k = rng.normal(size=(task.horizon, task.m + 1)) * 0.1
    K = rng.normal(size=(task.horizon, task.m + 1, task.n)) * 0.1
    args = (task.x_start, X, U, T, k, K, 0.5, task.u_lower, task.u_upper, tlo, thi, task.tau_min)
    for a, b in zip(problem.flow.forward_pass(*args), forward_pass(problem.flow, *args)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_compiled_box_qp_matches_reference():
    rng = np.random.default_rng(2)
    for _ in range(200):
        n = rng.integers(1, 6)
        A = rng.normal(size=(n, n))
        H = A @ A.T + 0.05 * np.eye(n) if rng.random() < 0.8 else A + A.T
        g, lo, hi = rng.normal(size=n) * 3, -rng.uniform(0, 2, n), rng.uniform(0, 2, n)
        x0 = rng.uniform(lo, hi)
        ref = box_qp(H, g, lo, hi, x0=x0)
        x, free, L, nf, status, it = box_qp_nb(H, g, lo, hi, x0)
        assert status == ref.status and it == ref.iterations
        np.testing.assert_allclose(x, ref.x, rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(free, ref.free)


def test_compiled_solve_matches_numpy_solve_on_the_quadcopter():
    problem = quadcopter_problem(199.0, horizon=30)
    a = solve(problem, max_iter=15, backend="numpy", warm_start=True)
    b = solve(problem, max_iter=15, warm_start=True)
    assert b.cost == pytest.approx(a.cost, rel=1e-9)
    np.testing.assert_allclose(b.U, a.U, rtol=1e-7, atol=1e-6)
