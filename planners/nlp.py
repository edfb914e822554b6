"""An independent check of the planner: the same discretized problem as a direct multiple-shooting NLP
solved by IPOPT (CasADi, the optional `nlp` extra).

Decision variables X (N+1, n), U (N, m), T (N,); constraints x_{k+1} = F(x_k, u_k, τ_k) with F the same
order-p Taylor polynomial (built here from the model's vector field with CasADi's own differentiation,
not from the generated kernels), x_0 = x_start, the control box and 0 ≤ τ ≤ τ_max, the task's obstacles
‖p(x_k) − center‖² ≥ r² (and state constraints g(x_k) ≥ 0) at x_1 … x_N; objective eq. (9).
Rule (11) and the trust region are algorithmic devices of BO-DDP and are not part of the NLP.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from bo_ddp_gym.integrators.build import vector_field_source
from bo_ddp_gym.tasks import Task


@dataclasses.dataclass
class NLPResult:
    X: np.ndarray
    U: np.ndarray
    T: np.ndarray
    cost: float
    energy: float
    time: float
    terminal_error: float
    success: bool
    status: str
    iterations: int
    solve_time_s: float


def available() -> bool:
    """Whether CasADi (the optional `nlp` extra) is installed, so that the IPOPT reference can run."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def taylor_flow_casadi(task: Task, order: int):
    """F(x, u, τ) as a CasADi Function, from eq. (13)-(14) with CasADi's jacobian."""
    import casadi as ca

    n, m = task.n, task.m
    ns: dict = {"np": ca}
    exec(vector_field_source(task.model), ns)
    x, u, tau = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("tau")
    f = ca.vertcat(*ns["f"](*[x[i] for i in range(n)], *[u[j] for j in range(m)]))
    psi, F, c = x, x, 1.0
    for q in range(1, order + 1):
        psi = ca.jacobian(psi, x) @ f
        c = c * tau / q
        F = F + c * psi
    return ca.Function("F", [x, u, tau], [F])


def solve_nlp(task: Task, order: int = 4, U0=None, T0=None, max_iter: int = 3000, tol: float = 1e-10,
              max_wall_time: float = 120.0, verbose: bool = False, warm: bool = False) -> NLPResult:
    """Solve eq. (9) for `task` by IPOPT from the initial guess (U0, T0) (default: u_ref clipped, τ_init).

    warm: start IPOPT's barrier at μ = 1e-6 with the guess barely pushed inside its bounds (IPOPT's warm-start
    options), so that it converges to the local optimum next to a guess that is one, instead of leaving it
    (measured on the car with two circles: from a plan at a constrained optimum, J = 7.8891, the default
    options went to another one, J = 7.9128)."""
    import casadi as ca

    n, m, N = task.n, task.m, task.horizon
    U0 = np.tile(np.clip(task.u_ref, task.u_lower, task.u_upper), (N, 1)) if U0 is None else np.asarray(U0)
    T0 = np.full(N, task.tau_init) if T0 is None else np.asarray(T0)
    F = taylor_flow_casadi(task, order)
    X0 = np.zeros((N + 1, n))
    X0[0] = task.x_start
    for k in range(N):
        X0[k + 1] = np.asarray(F(X0[k], U0[k], T0[k])).ravel()
    opti = ca.Opti()
    X, U, T = opti.variable(n, N + 1), opti.variable(m, N), opti.variable(1, N)
    opti.subject_to(X[:, 0] == task.x_start)
    Fmap = F.map(N)
    opti.subject_to(X[:, 1:] == Fmap(X[:, :-1], U, T))
    for j in range(m):
        opti.subject_to(opti.bounded(task.u_lower[j], U[j, :], task.u_upper[j]))
    opti.subject_to(opti.bounded(0.0, T, task.tau_max))
    xs = ca.SX.sym("xs", n)
    for ob in task.obstacles:  # every step state x_1 … x_N outside the ball / with g(x) ≥ 0
        g = ca.Function("g", [xs], [ob.symbolic([xs[i] for i in range(n)], ca)])
        opti.subject_to(g.map(N)(X[:, 1:]) >= 0)
    D = U - ca.repmat(ca.DM(task.u_ref), 1, N)
    energy = ca.sum2(ca.sum1(D * D) * T)
    e = X[:, -1] - ca.DM(task.x_target)
    opti.minimize(task.w_e * energy + task.w_t * ca.sum2(T) + task.w_f * ca.sumsqr(e))
    opti.set_initial(X, X0.T)
    opti.set_initial(U, U0.T)
    opti.set_initial(T, T0[None, :])
    opts = {"ipopt.max_iter": max_iter, "ipopt.tol": tol, "ipopt.acceptable_tol": 1e-8,
            "ipopt.max_wall_time": float(max_wall_time),
            "ipopt.print_level": 5 if verbose else 0, "print_time": False}
    if warm:
        opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6, "ipopt.bound_push": 1e-9,
                     "ipopt.bound_frac": 1e-9, "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9})
    opti.solver("ipopt", opts)
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        success, get = True, sol.value
    except RuntimeError:
        success, get = False, opti.debug.value
    stats = opti.stats()
    Us = np.clip(np.asarray(get(U)).reshape(m, N).T, task.u_lower, task.u_upper)
    Ts = np.clip(np.asarray(get(T)).ravel(), 0.0, task.tau_max)
    # report the cost of the controls rolled out, so an unconverged NLP cannot look better than it is
    Xs = np.zeros((N + 1, n))
    Xs[0] = task.x_start
    for k in range(N):
        Xs[k + 1] = np.asarray(F(Xs[k], Us[k], Ts[k])).ravel()
    d = Xs[-1] - task.x_target
    return NLPResult(X=Xs, U=Us, T=Ts, cost=task.total_cost(Xs, Us, Ts), energy=float(np.sum(task.energy(Us, Ts))),
                     time=float(Ts.sum()), terminal_error=float(np.sqrt(d @ d)), success=success,
                     status=str(stats.get("return_status")), iterations=int(stats.get("iter_count", -1)),
                     solve_time_s=time.perf_counter() - t0)
