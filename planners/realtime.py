"""Real-time iterations (RTI) for receding-horizon BO-DDP: a re-plan of a few BO-DDP iterations only.

    plan = real_time_iteration(problem, previous, shift=1, iterations=1)

In the spirit of acados' real-time iteration (Diehl, Bock & Schlöder 2005): at a re-plan the previous plan,
shifted by the steps taken, is already close to the optimum from the new state, so instead of solving to
convergence the re-plan takes one (or a few) BO-DDP iterations from it:

1. warm start with the shifted plan *and its gains*: the nominal is the closed-loop rollout
   û_k = [ū_k, τ̄_k] + K_k·(x_k − x̄_k) from the new start (the forward pass of planners.forward at α = 0),
   which already corrects a disturbance to first order (an open-loop shift re-plays the old controls
   from the wrong state and leaves the whole correction to the iterations);
2. each iteration as in planners.solver._ddp: derivatives of the flow, the box-QP backward pass with the
   Levenberg-Marquardt μ raised (Tassa's growing factor) until every free block is positive definite, a line-search forward pass
   accepted on actual vs expected reduction, rule (11) inside the forward pass; μ is carried from plan to
   plan: a re-plan starts one notch (SolverOptions.mu_factor) below the μ of the previous plan's last
   successful backward pass (SolveResult.mu) instead of at SolverOptions.mu_init — restarting at μ = 1
   cost the car at w_t/w_e = ∞ five failed backward passes per re-plan (μ ~ 700 is needed there), and a
   re-plan that starts at the optimum was rejected step after step while μ climbed;
3. it stops early, converged, when the expected reduction of the backward pass is below
   SolverOptions.tol_fun·|J| (the shifted plan was already optimal), ends a line search once the step's
   expected reduction falls below that tolerance (at w_t/w_e = ∞ a plan at its optimum otherwise tried all
   11 step sizes at every re-plan) and never runs the work a re-plan does
   not read (the KKT residual, the final-gain pass, multi-starts, interior-point stages), nor the
   derivatives again after a rejected step (the nominal did not move; 16 % of the derivative evaluations of
   an rti-3 episode of the quadcopter at w_t/w_e = ∞ under noise σ = 0.01 were such repeats);
4. optionally it works to a deadline (time_budget_s) instead of a fixed count: more iterations where they
   are cheap (a short remaining horizon), as many as fit where they are not. At w_t/w_e = ∞ under noise
   one iteration per re-plan leaves the quadcopter's closed-loop J ~30 % above the full-solve MPC's
   (benchmarks/mpc.py), because the corrections a minimum-time plan needs near its end take several.

The gains returned are those of the last backward pass, computed about the nominal before its accepted
step (one iteration old, as in any RTI scheme); the policy uses them only to warm-start the next re-plan.
"""
from __future__ import annotations

import math
import time

import numpy as np

from planners.forward import forward_pass
from planners.problem import Problem
from planners.solver import (SolveResult, SolverOptions, _passes, _regularization, _step_bounds, lower_mu,
                             raise_mu)


def shifted(plan: SolveResult, shift: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(X, U, T, K) of `plan` from its step `shift` on: the previous plan seen from `shift` steps later."""
    if not 0 <= shift < len(plan.T):
        raise ValueError(f"shift must be in [0, {len(plan.T)}) (the plan's steps), got {shift}")
    return plan.X[shift:], plan.U[shift:], plan.T[shift:], plan.K[shift:]


def positive_seconds(value) -> bool:
    """Whether `value` is a usable deadline: a finite real number > 0 (not a bool)."""
    return (isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and math.isfinite(value)
            and value > 0)


def warm_start_nominal(problem: Problem, previous: SolveResult, shift: int = 1, feedback: bool = True,
                       backend: str = "auto") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, U, T) a re-plan starts its iterations from: with feedback=True the better (lower J of eq. (9)) of
    the closed-loop rollout of `previous`'s plan shifted by `shift` steps from problem.task.x_start with its
    gains, û_k = [ū_k, τ̄_k] + K_k·(x_k − x̄_k) clipped to the box and rule (11) applied, and the shifted
    controls replayed open loop; with feedback=False the open-loop replay alone.

    Why both: the gains correct a disturbance to first order, but they are one iteration old, and far from
    their nominal a gain on τ can send the rollout somewhere much worse (measured: car, w_t/w_e = 1,
    σ = 0.01, noise seed 17 — the closed-loop nominal at 23 steps left cost 2,099 against ~1.8, and one
    iteration per re-plan never recovered: episode J 32.9 against 7.7). Comparing costs one more rollout."""
    X, U, T, _ = _warm_start(problem, previous, shift, feedback, backend, _line_search(problem, backend)[0])
    return X, U, T


def _warm_start(problem: Problem, previous: SolveResult, shift: int, feedback: bool, backend: str, cost):
    """warm_start_nominal's (X, U, T) and its cost J = cost(X, U, T), evaluated once."""
    task, flow = problem.task, problem.flow
    X0, U0, T0, K0 = shifted(previous, shift)
    N, m = len(T0), task.m
    if N != task.horizon:
        raise ValueError(f"the problem has {task.horizon} steps but the plan shifted by {shift} has {N} left")
    _, run_forward = _passes(backend, flow)
    args = (task.u_lower, task.u_upper, np.zeros(N), np.full(N, task.tau_max), task.tau_min)
    replay = run_forward(flow, task.x_start, X0, U0, T0, np.zeros((N, m + 1)), np.zeros_like(K0), 0.0, *args)
    if not feedback:
        return (*replay, cost(*replay))
    closed = run_forward(flow, task.x_start, X0, U0, T0, np.zeros((N, m + 1)), K0, 0.0, *args)
    if not np.all(np.isfinite(closed[0])):
        return (*replay, cost(*replay))
    J_closed = cost(*closed)
    if not np.all(np.isfinite(replay[0])):
        return (*closed, J_closed)
    J_replay = cost(*replay)
    return (*closed, J_closed) if J_closed <= J_replay else (*replay, J_replay)


def _line_search(problem: Problem, backend: str):
    """(cost(X, U, T), step_sizes(X, U, T, k, K, tau_lo, tau_hi) -> run(α)) for the iterations: the compiled
    cost of eq. (9) and the flow's bound forward pass (inputs prepared once per line search) when the
    compiled backend is available (and the cost is eq. (9) alone), else Problem.cost and planners.forward's
    forward_pass (the references)."""
    task, flow = problem.task, problem.flow
    lo, hi, tau_min = task.u_lower, task.u_upper, task.tau_min
    if backend == "auto" and flow.backend == "c" and not problem.constrained:
        from planners.kernels import cost_nb

        w = (task.u_ref, task.x_target, float(task.w_e), float(task.w_t), float(task.w_f))

        def cost(X, U, T):
            return float(cost_nb(X, U, T, *w))

        def step_sizes(X, U, T, k, K, tau_lo, tau_hi):
            return flow.bound_forward_pass(task.x_start, X, U, T, k, K, lo, hi, tau_lo, tau_hi, tau_min)

        return cost, step_sizes

    def step_sizes_numpy(X, U, T, k, K, tau_lo, tau_hi):
        return lambda alpha: forward_pass(flow, task.x_start, X, U, T, k, K, alpha, lo, hi, tau_lo, tau_hi, tau_min)

    return problem.cost, step_sizes_numpy


def real_time_iteration(problem: Problem, previous: SolveResult, shift: int = 1, iterations: int = 1,
                        options: SolverOptions | None = None, feedback: bool = True,
                        time_budget_s: float | None = None) -> SolveResult:
    """A re-plan of `problem` (its x_start is the new state, its horizon the steps left) from `previous`
    shifted by `shift` steps: at most `iterations` BO-DDP iterations (module docstring).

    previous: the last plan (any SolveResult with X (N'+1, n), U (N', m), T (N',), K (N', m+1, n));
    previous.mu (the μ of its last successful backward pass), if finite, sets the μ the iterations start
    from (previous.mu / options.mu_factor; NaN: options.mu_init). The problem's horizon must equal the
    steps the shifted plan has left. feedback=False warm-starts with the shifted controls
    alone (the open-loop shift; for the measurements of docs/mpc.md). Returns a SolveResult whose
    `iterations` counts the backward passes taken, `converged` says the expected reduction fell below
    options.tol_fun·|J| and `mu` is the μ of its last successful backward pass; `history` is empty.

    time_budget_s (optional, > 0): a deadline for the re-plan, counted from the call. The first iteration
    always runs; a further one starts only if the time spent so far plus the longest iteration of this
    re-plan fits in the budget (the reason then says "time budget"). A deadline makes the number of
    iterations depend on the machine's speed, so runs with one are not bit-for-bit reproducible; `iterations`
    stays the cap."""
    opt = options or SolverOptions()
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    if time_budget_s is not None and not positive_seconds(time_budget_s):
        raise ValueError(f"time_budget_s must be a finite number of seconds > 0 or None, got {time_budget_s!r}")
    if problem.barrier > 0 or problem.warm_start:
        raise ValueError("real_time_iteration re-plans eq. (9) itself: got a barrier or warm-start problem")
    task, flow = problem.task, problem.flow
    m, N = task.m, task.horizon
    start = time.perf_counter()
    run_backward, _ = _passes(opt.backend, flow)
    reg, scaled = _regularization(opt, task)
    cost, step_sizes = _line_search(problem, opt.backend)
    X, U, T, J = _warm_start(problem, previous, shift, feedback, opt.backend, cost)
    mu = previous.mu / opt.mu_factor if math.isfinite(previous.mu) else opt.mu_init  # one notch below the last
    k_ff, K_fb = np.zeros((N, m + 1)), previous.K[shift:]
    dmu, mu_ok = 1.0, math.nan
    converged, reason, done = False, "iteration limit (real-time iteration)", 0
    longest = 0.0   # the longest iteration so far [s]: what the next one is expected to take at most
    derivatives_stale = True   # whether the nominal moved since its derivatives were taken
    for done in range(1, iterations + 1):
        began = time.perf_counter()
        if done > 1 and time_budget_s is not None and began - start + longest > time_budget_s:
            done -= 1
            reason = f"time budget {1e3 * time_budget_s:g} ms (real-time iteration)"
            break
        if derivatives_stale:   # after a rejected step the nominal is unchanged: its derivatives still hold
            _, Fz, Fzz = flow.derivatives(X[:-1], U, T)
            lz, lzz = problem.stage_derivatives(U, T, X)
            Vx_N, Vxx_N = problem.terminal_derivatives(X[-1])
            tau_lo, tau_hi, lower, upper = _step_bounds(task, U, T, False)
            derivatives_stale = False
        while True:  # Tassa's schedule: μ grows by a factor that itself grows while the pass keeps failing
            bp = run_backward(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu, opt.second_order, reg, scaled)
            if bp.ok or mu > opt.mu_max:
                break
            mu, dmu = raise_mu(mu, dmu, opt)
        if not bp.ok:
            reason = f"regularization exceeded mu_max={opt.mu_max:g} in the backward pass (real-time iteration)"
            break
        mu_ok = mu
        k_ff, K_fb = bp.k, bp.K
        if -(bp.dV[0] + bp.dV[1]) < opt.tol_fun * abs(J):
            converged, reason = True, "small expected reduction (real-time iteration)"
            break
        accepted = False
        search = step_sizes(X, U, T, bp.k, bp.K, tau_lo, tau_hi)
        for alpha in opt.alphas:
            expected = -(alpha * bp.dV[0] + alpha ** 2 * bp.dV[1])
            if expected < opt.tol_fun * abs(J):
                break   # the shorter steps left cannot gain more than the stopping tolerance: no step this time
            Xn, Un, Tn = search(alpha)
            if not np.all(np.isfinite(Xn)):
                continue
            Jn = cost(Xn, Un, Tn)
            actual = J - Jn
            if actual > 0 and (expected <= 0 or actual / expected > opt.z_min):
                accepted = True
                break
        if accepted:
            X, U, T, J = Xn, Un, Tn, Jn
            derivatives_stale = True
            mu, dmu = lower_mu(mu, dmu, opt)
        else:
            mu, dmu = raise_mu(mu, dmu, opt)
        longest = max(longest, time.perf_counter() - began)
    d = X[-1] - task.x_target
    return SolveResult(X=X, U=U, T=T, k=k_ff, K=K_fb, cost=J, energy=float(np.sum(task.energy(U, T))),
                       time=float(np.sum(T)), terminal_error=float(np.sqrt(d @ d)), converged=converged, reason=reason,
                       iterations=done, solve_time_s=time.perf_counter() - start, history=[], problem=problem, mu=mu_ok)
