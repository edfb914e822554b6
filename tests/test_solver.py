"""BO-DDP solver: one-iteration LQ solution, bounds, monotone cost, bad input, env replay."""
import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import sympy

from bo_ddp_gym.models.base import DynamicsModel
from bo_ddp_gym.tasks import Task, car_task
from planners.problem import Problem, car_problem
from planners.forward import forward_pass
from planners.solver import SolverOptions, solve


@dataclasses.dataclass(frozen=True)
class LinearParams:
    damping: float = 0.3


class DampedDoubleIntegrator(DynamicsModel):
    """ẋ = A·x + B·u with x = [p1, p2, v1, v2], u = [a1, a2] (a linear model: the LQ test)."""

    name = "linear_test"
    state_names = ("p1", "p2", "v1", "v2")
    control_names = ("a1", "a2")
    Params = LinearParams

    def _vector_field(self, x, u):
        c = sympy.Float(self.params.damping)
        return [x[2], x[3], -c * x[2] + u[0] + 0.5 * u[1], -c * x[3] + u[1]]

    x_start = property(lambda self: np.array([1.0, -1.0, 0.0, 0.5]))
    x_target = property(lambda self: np.array([0.0, 0.0, 0.0, 0.0]))
    u_lower = property(lambda self: np.full(2, -100.0))
    u_upper = property(lambda self: np.full(2, 100.0))


def lq_problem(N=30, tau=0.1):
    model = DampedDoubleIntegrator()
    task = Task(model=model, horizon=N, x_start=model.x_start, x_target=model.x_target, w_e=1.0, w_t=0.0, w_f=50.0,
                u_lower=model.u_lower, u_upper=model.u_upper, tau_max=0.2, tau_min=1e-4, tau_trust=0.01,
                tau_init=tau, u_ref=np.zeros(2), start_spread=np.zeros(4))
    # eq. (10) with τ fixed: an LQ problem x+ = A_d x + B_d u, cost w_e1·Σ|u|² + w_f1·|x_N|²
    return Problem.from_task(task).for_warm_start(w_e1=0.7, w_f1=50.0)


def discrete_matrices(flow, tau):
    _, Fz, _ = flow.derivatives(np.zeros(4), np.zeros(2), tau)
    return Fz[:, :4], Fz[:, 4:6]


def test_lq_problem_is_solved_in_one_iteration_and_matches_riccati():
    from scipy.linalg import solve as lin_solve

    problem = lq_problem()
    N, tau = problem.task.horizon, problem.task.tau_init
    A, B = discrete_matrices(problem.flow, tau)
    # finite-horizon discrete Riccati recursion (P_N = Q_f, no running state cost, R = w_e1·I)
    R, P = 0.7 * np.eye(2), 50.0 * np.eye(4)
    gains = []
    for _ in range(N):
        Kt = -lin_solve(R + B.T @ P @ B, B.T @ P @ A, assume_a="pos")
        P = A.T @ P @ (A + B @ Kt)
        P = 0.5 * (P + P.T)
        gains.append(Kt)
    gains = gains[::-1]
    x = problem.task.x_start
    U_opt = []
    for Kt in gains:
        U_opt.append(Kt @ x)
        x = A @ x + B @ U_opt[-1]
    J_opt = 0.7 * np.sum(np.square(U_opt)) + 50.0 * x @ x
    res = solve(problem, options=SolverOptions(mu_init=0.0, mu_min=0.0))
    first = res.history[0]
    assert first.accepted and first.alpha == 1.0
    assert res.cost == pytest.approx(J_opt, rel=1e-10)
    assert res.converged and res.iterations <= 2
    np.testing.assert_allclose(res.U, np.array(U_opt), rtol=1e-7, atol=1e-9)
    for t in (0, N // 2, N - 1):  # DDP's feedback gains are the Riccati gains (τ row fixed, so zero)
        np.testing.assert_allclose(res.K[t][:2], gains[t], rtol=1e-6, atol=1e-9)
    assert np.all(res.K[:, 2] == 0) and np.all(res.T == tau)


def test_second_order_terms_of_a_linear_model_are_its_tau_blocks_and_change_the_step():
    """For ẋ = Ax + Bu the flow's x-x, x-u and u-u second derivatives vanish and only the τ blocks remain:
    with τ fixed (eq. 10) the V_x·F_zz term has no effect, with τ free it changes the backward pass."""
    fixed = lq_problem()
    flow = fixed.flow
    _, _, Fzz = flow.derivatives(np.array([1.0, -1.0, 0.2, 0.5]), np.array([3.0, -2.0]), 0.1)
    assert np.all(Fzz[:, :6, :6] == 0) and np.abs(Fzz[:, :6, 6]).max() > 0.1
    fo = solve(fixed, options=SolverOptions(mu_init=0.0, mu_min=0.0, second_order=False))
    so = solve(fixed, options=SolverOptions(mu_init=0.0, mu_min=0.0))
    assert fo.cost == pytest.approx(so.cost, rel=1e-12)
    free = _minimum_time_lq(DampedDoubleIntegrator(), w_e=1.0)
    first = [solve(free, max_iter=1, barrier="off", second_order=s).history[0] for s in (False, True)]
    assert abs(first[0].expected - first[1].expected) > 1e-3 * abs(first[1].expected)


@pytest.fixture(scope="module")
def car_solution():
    costs = []
    res = solve(car_problem(1.0, horizon=40, tau_init=0.08), max_iter=60, callback=lambda rec: costs.append(rec),
                tau_starts=())
    return res, costs


def test_plan_satisfies_bounds_exactly_and_cost_decreases(car_solution):
    res, records = car_solution
    task = car_task(1.0)
    assert np.all(res.U >= task.u_lower) and np.all(res.U <= task.u_upper)
    assert np.all(res.T >= 0) and np.all(res.T <= task.tau_max)
    assert np.all((res.T == 0) | (res.T > task.tau_min))  # rule (11)
    accepted = [r.cost for r in res.history if r.accepted]
    assert len(accepted) > 10
    assert all(b < a for a, b in zip(accepted, accepted[1:]))
    assert records and all(r in res.history for r in records)  # the callback saw the iterations
    assert np.all(np.isfinite(res.X)) and res.terminal_error < 0.05
    # the reported numbers against an independent evaluation: the numpy flow and eq. (9) written out here
    from bo_ddp_gym import TaylorFlow
    X = TaylorFlow(task.model, order=4, backend="numpy").rollout(task.x_start, res.U, res.T)
    np.testing.assert_allclose(res.X, X, rtol=1e-10, atol=1e-12)
    energy = float(np.sum(np.sum(res.U**2, axis=1) * res.T))
    J = 1.0 * energy + 1.0 * float(np.sum(res.T)) + 5000.0 * float(np.sum((X[-1] - [2, 3, np.pi / 2, 0]) ** 2))
    assert res.energy == pytest.approx(energy, rel=1e-12) and res.cost == pytest.approx(J, rel=1e-10)
    assert res.time == pytest.approx(float(np.sum(res.T)), rel=1e-14)
    assert res.K.shape == (40, 3, 4) and res.k.shape == (40, 3)


def test_env_replay_of_a_plan_returns_minus_its_cost(car_solution):
    res, _ = car_solution
    env = gym.make("BODDP-Car-v0", horizon=40)
    env.reset(seed=0)
    R = sum(env.step(np.r_[u, t])[1] for u, t in zip(res.U, res.T))
    assert R == pytest.approx(-res.cost, rel=1e-9)


def test_iteration_trust_region_limits_tau_moves():
    res = solve(car_problem(1.0, horizon=20), max_iter=1, tau_starts=())
    assert res.history[0].accepted
    moves = res.T - 0.05
    assert np.all(np.abs(moves) <= 0.005 + 1e-15) and moves.max() >= 0.005 - 1e-12  # grows; the region binds
    shrink = solve(car_problem(math.inf, horizon=20, w_f=0.0), max_iter=1, barrier="off", tau_starts=())  # J = Στ: all shrink
    moves = shrink.T - 0.05
    assert np.all(np.abs(moves) <= 0.005 + 1e-15) and moves.min() <= -0.005 + 1e-12


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_rule_11_sets_steps_at_or_below_tau_min_to_zero_inside_the_solver(backend):
    """Pure minimum time (w_f = 0: ∂J/∂τ = 1) from τ₀ = 45 ms with τ_min = 41 ms: the first step shrinks
    every τ by the 5 ms trust region, into (0, τ_min], where the forward pass must set it to 0 (rule 11)."""
    problem = car_problem(math.inf, horizon=20, tau_init=0.045, tau_min=0.041, w_f=0.0)
    res = solve(problem, max_iter=1, barrier="off", backend=backend)
    assert res.history[0].accepted and np.any(res.T == 0)
    assert not np.any((res.T > 0) & (res.T <= 0.041))


def test_both_forward_passes_apply_rule_11():
    problem = car_problem(1.0, horizon=6)
    task, flow = problem.task, problem.flow
    U, T = np.zeros((6, 2)), np.full(6, 0.05)
    X = flow.rollout(task.x_start, U, T)
    k = np.zeros((6, 3))
    k[:, -1] = [-0.04995, -0.04991, -0.049, 0.0, -0.05, -0.0498]  # τ → 5e-5, 9e-5, 1e-3, 0.05, 0, 2e-4
    args = (task.x_start, X, U, T, k, np.zeros((6, 3, 4)), 1.0, task.u_lower, task.u_upper, np.zeros(6),
            np.full(6, 0.1), task.tau_min)
    for Xn, Un, Tn in (flow.forward_pass(*args), forward_pass(flow, *args)):
        np.testing.assert_allclose(Tn, [0.0, 0.0, 0.001, 0.05, 0.0, 0.0002], rtol=1e-12, atol=0)


def test_zero_step_reseeding_lowers_the_hamiltonian_and_saves_iterations():
    from planners.solver import _hamiltonian, _reseed_zero_steps

    problem = car_problem(1.0)
    task = problem.task
    partial = solve(problem, max_iter=40, U0=np.zeros((100, 2)), tau_starts=())
    U, T = partial.U.copy(), partial.T.copy()
    T[::4] = 0.0  # force zero steps
    X = problem.flow.rollout(task.x_start, U, T)
    from planners.backward import backward_pass
    _, Fz, Fzz = problem.flow.derivatives(X[:-1], U, T)
    lz, lzz = problem.stage_derivatives(U, T)
    Vx_N, Vxx_N = problem.terminal_derivatives(X[-1])
    lower = np.concatenate([task.u_lower - U, -T[:, None]], 1)
    upper = np.concatenate([task.u_upper - U, (task.tau_max - T)[:, None]], 1)
    for mu in 10.0 ** np.arange(0, 10):  # as the solver does: raise μ until every free block is PD
        bp = backward_pass(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu, True, np.ones(3), False)
        if bp.ok:
            break
    zero = np.nonzero(T == 0)[0]
    H_before, _ = _hamiltonian(problem, X[zero], U[zero], bp.Vx[zero + 1])
    before = U.copy()
    assert _reseed_zero_steps(problem, X, U, T, bp.Vx)
    H_after, _ = _hamiltonian(problem, X[zero], U[zero], bp.Vx[zero + 1])
    assert np.all(H_after <= H_before) and np.any(H_after < H_before - 1e-6 * np.abs(H_before))
    assert np.array_equal(U[T > 0], before[T > 0])  # only τ = 0 steps move (J unchanged)
    # and on the paper's car at ratio 1 it is what keeps the iteration count low (83 vs ~760 without)
    with_reseed = solve(problem, U0=np.zeros((100, 2)), tau_starts=())   # one start from the paper's τ₀
    without = solve(problem, U0=np.zeros((100, 2)), reseed_zero_steps=False, tau_starts=())
    assert with_reseed.converged and with_reseed.iterations < 200 < 400 < without.iterations


def test_bad_input_raises_value_error():
    with pytest.raises(ValueError, match="x_start must be finite"):
        car_problem(1.0, x_start=[np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="infeasible control bounds"):
        car_problem(1.0, u_lower=[1.0, -2.0], u_upper=[-1.0, 2.0])
    with pytest.raises(ValueError, match="horizon must be an integer >= 1, got 0"):
        car_problem(1.0, horizon=0)
    with pytest.raises(ValueError, match="tau_max must be finite and > 0"):
        car_problem(1.0, tau_max=-0.1)
    with pytest.raises(ValueError, match="w_t_over_w_e must be >= 0"):
        car_problem(-1.0)
    problem = car_problem(1.0, horizon=10)
    with pytest.raises(ValueError, match=r"U0 must have shape \(10, 2\)"):
        solve(problem, U0=np.zeros((9, 2)))
    with pytest.raises(ValueError, match=r"T0 must have shape \(10,\)"):
        solve(problem, T0=np.zeros(11))
    with pytest.raises(ValueError, match="U0 must lie inside the control box"):
        solve(problem, U0=np.full((10, 2), 5.0))
    with pytest.raises(ValueError, match="T0 must lie in"):
        solve(problem, T0=np.full(10, 0.5))
    with pytest.raises(ValueError, match="U0 must be finite"):
        solve(problem, U0=np.full((10, 2), np.nan))


@pytest.mark.parametrize("warm, barrier", [(False, 0.0), (True, 0.0), (False, 0.03)])
def test_cost_derivatives_match_finite_differences(warm, barrier):
    from planners.problem import quadcopter_problem

    problem = quadcopter_problem(9.0, horizon=3).with_barrier(barrier)
    if warm:
        problem = problem.for_warm_start(0.3, 100.0)
    task, n, m = problem.task, problem.n, problem.m
    rng = np.random.default_rng(4)
    U, T = rng.uniform(601, 649, (3, 4)), rng.uniform(0.01 if barrier else 0.0, 0.09, 3)
    lz, lzz = problem.stage_derivatives(U, T)

    def stage(z):  # the stage cost as a function of z = [x, u, τ]
        u, tau = z[n:n + m], z[-1]
        d = u - task.u_ref
        if warm:
            return problem.w_e1 * d @ d
        return float(task.stage_cost(u, tau)) + problem.barrier_cost(u[None], np.array([tau]))

    h = 1e-5 if barrier else 1e-4  # the barrier's curvature changes on the scale of τ ≥ 0.01
    for k in range(3):
        z = np.concatenate([np.zeros(n), U[k], [T[k]]])
        E = np.eye(z.size) * h
        g = np.array([(stage(z + e) - stage(z - e)) / (2 * h) for e in E])
        Hs = np.array([[(stage(z + a + b) - stage(z + a - b) - stage(z - a + b) + stage(z - a - b)) / (4 * h * h)
                        for b in E] for a in E])
        np.testing.assert_allclose(lz[k], g, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(lzz[k], Hs, rtol=1e-5, atol=1e-4 if not barrier else 1e-3)
    x = rng.normal(size=n)
    Vx, Vxx = problem.terminal_derivatives(x)
    w = 100.0 if warm else task.w_f
    np.testing.assert_allclose(Vx, 2 * w * (x - task.x_target))
    np.testing.assert_allclose(Vxx, 2 * w * np.eye(n))


@pytest.mark.parametrize("system", ["car", "quadcopter"])
def test_adjoint_cost_gradient_matches_finite_differences(system):
    from planners.optimality import cost_gradient
    from planners.problem import quadcopter_problem

    problem = car_problem(1.0, horizon=6) if system == "car" else quadcopter_problem(9.0, horizon=6)
    task = problem.task
    rng = np.random.default_rng(5)
    U = rng.uniform(task.u_lower, task.u_upper, (6, task.m))
    T = rng.uniform(0.02, 0.08, 6)
    G = cost_gradient(problem, U, T)

    def J(U, T):
        return problem.cost(problem.flow.rollout(task.x_start, U, T), U, T)

    for t in range(6):
        for j in range(task.m + 1):
            h = 1e-6 * (1.0 if j == task.m else max(1.0, abs(U[t, j])))
            Up, Um, Tp, Tm = U.copy(), U.copy(), T.copy(), T.copy()
            if j < task.m:
                Up[t, j] += h
                Um[t, j] -= h
            else:
                Tp[t] += h
                Tm[t] -= h
            fd = (J(Up, Tp) - J(Um, Tm)) / (2 * h)
            assert G[t, j] == pytest.approx(fd, rel=1e-5, abs=1e-6 * max(1.0, abs(fd)))


def test_kkt_residual_vanishes_at_the_lq_optimum_and_not_before():
    from planners.optimality import kkt_residual

    problem = lq_problem()
    res = solve(problem, options=SolverOptions(mu_init=0.0, mu_min=0.0))
    assert res.kkt_residual < 1e-9
    start = np.zeros((problem.task.horizon, 2))
    assert kkt_residual(problem, start, res.T) > 1e-3


def test_kkt_residual_ignores_gradients_that_push_against_an_active_bound():
    from planners.optimality import cost_gradient, kkt_residual

    # pure minimum time (J = Στ): every τ wants to shrink, ∂J/∂τ = 1. With τ at its upper bound the
    # residual is 1·τ_max/J; with every τ at 0 (its lower bound) the gradient pushes against the bound
    problem = car_problem(float("inf"), horizon=5, w_f=0.0)
    U = np.zeros((5, 2))
    np.testing.assert_allclose(cost_gradient(problem, U, np.full(5, 0.1))[:, -1], 1.0)
    assert kkt_residual(problem, U, np.full(5, 0.1)) == pytest.approx(0.1 / 0.5)
    assert kkt_residual(problem, U, np.full(5, 1e-9)) == pytest.approx(0.1 / 5e-9)  # near, not on, the bound
    assert kkt_residual(problem, U, np.zeros(5)) == 0.0


class RescaledIntegrator(DampedDoubleIntegrator):
    """The same system with controls in other units: u' = 40·u (the bounds scale with them)."""

    name = "linear_test_rescaled"
    scale = 40.0

    def _vector_field(self, x, u):
        return super()._vector_field(x, [ui / self.scale for ui in u])

    u_lower = property(lambda self: np.full(2, -2.0 * self.scale))
    u_upper = property(lambda self: np.full(2, 2.0 * self.scale))


def _minimum_time_lq(model, w_e):
    task = Task(model=model, horizon=20, x_start=model.x_start, x_target=model.x_target, w_e=w_e, w_t=1.0, w_f=50.0,
                u_lower=model.u_lower, u_upper=model.u_upper, tau_max=0.2, tau_min=1e-4, tau_trust=0.01,
                tau_init=0.1, u_ref=np.zeros(2), start_spread=np.zeros(4))
    return Problem.from_task(task, backend="numpy")


@pytest.mark.parametrize("regularization, invariant", [("normalized", True), ("fixed", False)])
def test_normalized_regularization_does_not_depend_on_control_units(regularization, invariant):
    class Original(RescaledIntegrator):
        name = "linear_test_unit_scale"
        scale = 1.0

    runs = []
    for model in (Original(), RescaledIntegrator()):
        problem = _minimum_time_lq(model, w_e=0.05 / model.scale**2)  # the same cost in both units
        runs.append(solve(problem, max_iter=15, regularization=regularization, mu_init=10.0))
    costs = [np.array([h.cost for h in r.history]) for r in runs]
    same = len(costs[0]) == len(costs[1]) and np.allclose(costs[0], costs[1], rtol=1e-9)
    assert same == invariant
    if invariant:
        np.testing.assert_allclose(runs[1].U / RescaledIntegrator.scale, runs[0].U, rtol=1e-7, atol=1e-9)


def test_unknown_regularization_is_rejected():
    with pytest.raises(ValueError, match="regularization must be"):
        solve(car_problem(1.0, horizon=5), max_iter=1, regularization="diagonal")


def test_barrier_cost_is_infinite_outside_the_open_box_and_zero_when_off():
    problem = car_problem(math.inf, horizon=2)
    U, T = np.zeros((2, 2)), np.full(2, 0.05)
    assert problem.barrier_cost(U, T) == 0.0
    barred = problem.with_barrier(1e-3)
    assert np.isfinite(barred.barrier_cost(U, T)) and barred.barrier_cost(U, T) > 0  # slacks below the widths
    assert barred.barrier_cost(U, np.array([0.05, 0.0])) == math.inf                 # τ = 0 is on the boundary
    assert barred.barrier_cost(np.array([[0.0, 2.0], [0.0, 0.0]]), T) == math.inf     # u_v at its bound


class DoubleIntegrator(DynamicsModel):
    """p̈ = a, |a| ≤ 1: from rest at 0 to rest at 1 takes at least 2 s (accelerate 1 s, brake 1 s)."""

    name = "double_integrator_test"
    state_names = ("p", "v")
    control_names = ("a",)
    Params = LinearParams

    def _vector_field(self, x, u):
        return [x[1], u[0]]

    x_start = property(lambda self: np.zeros(2))
    x_target = property(lambda self: np.array([1.0, 0.0]))
    u_lower = property(lambda self: np.array([-1.0]))
    u_upper = property(lambda self: np.array([1.0]))


@pytest.mark.parametrize("barrier", ["on", "off"])
def test_minimum_time_problem_reaches_the_bang_bang_optimum(barrier):
    model = DoubleIntegrator()
    task = Task(model=model, horizon=20, x_start=model.x_start, x_target=model.x_target, w_e=0.0, w_t=1.0,
                w_f=1e4, u_lower=model.u_lower, u_upper=model.u_upper, tau_max=0.2, tau_min=1e-4, tau_trust=0.01,
                tau_init=0.15, u_ref=np.zeros(1), start_spread=np.zeros(2))
    problem = Problem.from_task(task, order=2, backend="numpy")  # order 2 is exact for this model
    res = solve(problem, max_iter=1000, barrier=barrier)
    assert abs(res.cost - 2.0) < 1e-4 and abs(res.time - 2.0) < 2e-4 and res.terminal_error < 1e-3
    moving = res.T > 0.02  # the steps that carry the motion: full thrust, then full braking
    a = res.U[moving, 0]
    assert np.all(np.abs(np.abs(a) - 1.0) < 1e-6) and np.all(np.diff(a) <= 0)
    assert res.cost == pytest.approx(task.total_cost(res.X, res.U, res.T), rel=1e-12)  # the barrier is gone
    assert bool(res.stages) == (barrier == "on")


def test_interior_point_stages_keep_the_plan_inside_the_box_and_lower_each_barrier_problem():
    problem = car_problem(math.inf, horizon=30)
    res = solve(problem, max_iter=400, tau_starts=())  # w_e = 0: barrier "auto" is on
    weights = [st["barrier"] for st in res.stages]
    assert weights == sorted(weights, reverse=True) and len(weights) == 5
    assert res.iterations == sum(st["iterations"] for st in res.stages) + sum(h.barrier == 0 for h in res.history)
    for w in weights:
        costs = [h.cost for h in res.history if h.barrier == w and h.accepted]
        assert costs and np.all(np.diff(costs) <= 1e-12 * abs(costs[0]))
    t = problem.task
    assert np.all(res.U >= t.u_lower) and np.all(res.U <= t.u_upper)
    assert np.all(res.T >= 0) and np.all(res.T <= t.tau_max) and np.all((res.T == 0) | (res.T > t.tau_min))
    off = solve(problem, max_iter=400, barrier="off", tau_starts=())
    assert off.stages == [] and res.cost < off.cost


def test_unknown_barrier_mode_is_rejected():
    with pytest.raises(ValueError, match="barrier must be"):
        solve(car_problem(1.0, horizon=5), max_iter=1, barrier="yes")


def test_auto_barrier_falls_back_to_the_interior_point_stages_and_keeps_the_better_plan():
    problem = car_problem(1.0, horizon=30)  # w_e > 0: box-QP iterations first
    runs = {mode: solve(problem, max_iter=5, barrier=mode) for mode in ("auto", "off", "on")}
    assert not runs["off"].converged  # 5 iterations are not enough, so "auto" also runs the stages
    assert runs["auto"].cost == min(runs["off"].cost, runs["on"].cost)
    assert runs["auto"].iterations == runs["off"].iterations + runs["on"].iterations
    converged = solve(problem, max_iter=500)
    assert converged.converged and converged.stages == []  # a converged box-QP solve is returned as is


def test_interior_point_fallback_rescues_a_stalled_box_qp_solve():
    from planners.problem import cartpole_problem

    problem = cartpole_problem(1.0)
    off, auto = solve(problem, barrier="off", max_iter=500, tau_starts=()), solve(problem, max_iter=500, tau_starts=())
    assert not off.converged and auto.stages
    assert auto.cost < off.cost * (1 - 1e-3)  # box-QP alone stalls 4e-3 above IPOPT's 23.155; auto is at 4e-5
    pytest.importorskip("casadi", reason="the `nlp` extra is not installed")
    from planners.nlp import solve_nlp

    nlp = min((solve_nlp(problem.task), solve_nlp(problem.task, U0=auto.U, T0=auto.T)), key=lambda r: r.cost)
    assert auto.cost / nlp.cost - 1 < 1e-4 < off.cost / nlp.cost - 1
