"""BO-DDP with obstacles: an augmented Lagrangian outer loop around the solver (ALTRO-style).

    result = solve_constrained(car_problem(1.0, obstacles=[(0.6, 2.2, 0.35)]))
    result.violation          # max over step states and obstacles of r² − ‖p − center‖² (≤ 0: feasible)

The paper constrains only the boxes of u and τ (its remark after eq. 9). The task's obstacles add
c_kj = r_j² − ‖p(x_k) − center_j‖² ≤ 0 at every step state x_1 … x_N (for a general state constraint
g_j(x) ≥ 0, a tasks.StateConstraint, c_kj = −g_j(x_k)). Each outer iteration solves
J + Σ (max(0, λ + ρc)² − λ²)/(2ρ) (planners.problem.Problem.constraint_cost) with BO-DDP, warm-started
from the previous plan, then updates λ ← max(0, λ + ρc) and raises ρ by `penalty_factor` — the
Powell-Hestenes-Rockafellar method with ALTRO's schedule (Howell, Jackson & Manchester 2019). It stops when every step state is outside every obstacle to `tol` (in the squared
distance's units) and the last inner solve converged.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from planners.problem import Problem
from planners.solver import SolveResult, SolverOptions, solve


def carried_multipliers(plan: SolveResult | None, shift: int) -> dict:
    """{"multipliers", "penalty"} of the constrained problem `plan` was solved on, its multipliers shifted by
    `shift` steps (the rows of the steps still ahead), or {} when that plan carries none: what a re-plan from
    `shift` steps later starts its augmented Lagrangian from (MPC, real-time iterations, DAgger's labels)."""
    before = None if plan is None else plan.problem
    if before is None or not before.constrained:
        return {}
    # a state-barrier plan (solve_state_barrier) carries its multiplier estimate μ/g; with ρ = 1e4 the augmented
    # Lagrangian started there stays in the plan's homotopy class (measured on the car with two circles)
    return {"multipliers": before.multipliers[shift:], "penalty": before.penalty if before.penalty > 0 else 1e4}


def solve_constrained(problem: Problem, U0=None, T0=None, options: SolverOptions | None = None, tol: float = 1e-6,
                      penalty: float = 10.0, penalty_factor: float = 10.0, max_outer: int = 20,
                      multipliers: np.ndarray | None = None, intermediate_tol: tuple = (1e-6, 1e-5),
                      penalty_max: float = 1e8, improvement_tol: float = 1e-8,
                      **option_overrides) -> SolveResult:
    """Minimize eq. (9) with the task's obstacles (module docstring). Without obstacles this is `solve`.

    intermediate_tol: (tol_fun, tol_grad) of the inner solves until the violation is within 10·tol (ALTRO's
    intermediate tolerances: measured on the car with two circles, 566 → ~350 inner iterations for the same
    plan); the last inner solve uses the options' own. multipliers (N, K) and penalty start the outer loop (a re-plan passes its previous plan's, shifted:
    BODDPPolicy's MPC); by default λ = 0, ρ = 10. A start within tol of an obstacle's boundary is allowed
    (a plan's own states are feasible only to tol); one deeper inside raises ValueError.

    Rounds after the first continue from the last plan with box-QP iterations only (barrier "off", as MPC
    re-plans do): measured on the quadcopter at w_t/w_e = ∞ with a sphere on its path, re-running the
    interior-point stages from a plan at its bang-bang bounds pulled it off them every round (J 2.996, 2.2 %
    above IPOPT, 5,028 iterations, not converged); without them J 2.942 (+0.34 %), 1,786 iterations.

    A feasible round counts as better only if it lowers J by more than improvement_tol (relative): measured
    on the car at ∞, whose w_e = 0 inner solves end at their iteration limit, rounds 3-12 each spent 1,000
    iterations lowering J by 1e-9 relative (11,226 iterations, 18 s) where two stale rounds now end it.

    ρ grows to at most penalty_max (ALTRO's 1e8: beyond it the backward pass of the quadcopter at w_t/w_e = ∞
    failed and its plan jumped from J ≈ 3 to 196). Returns the best feasible inner solve's plan (the
    lowest J among the rounds at the final tolerances whose step states are within tol; it stops at a
    converged one, or after two feasible rounds without a lower J, which also counts as converged; the last
    plan if none was feasible),
    with cost, energy and time of eq. (9) itself (the augmented terms removed), `violation` (max r² − ‖p − center‖² over the step states: ≤ tol means feasible), `outer`
    records (ρ, violation, inner iterations, J) and the total iterations; `converged` is False, with the
    reason saying so, when the violation is still above tol after max_outer outer iterations."""
    task = problem.task
    if not task.obstacles:
        return solve(problem, U0=U0, T0=T0, options=options, **option_overrides)
    inside = -task.clearances(task.x_start[None])[0]
    if np.any(inside > tol):
        j = int(np.argmax(inside))
        ob = task.obstacles[j]
        what = (f"obstacle {j} (center {ob.center}, radius {ob.radius}): r² − ‖p − center‖²" if hasattr(ob, "radius")
                else f"the region excluded by constraint {j} ({ob}): −g(x_start)")
        raise ValueError(f"x_start is inside {what} = {inside[j]:.3g} > tol = {tol:g}; no plan can start there")
    for name, value, low in (("tol", tol, 0.0), ("penalty", penalty, 0.0), ("penalty_factor", penalty_factor, 1.0)):
        if not (np.isfinite(value) and value > low):
            raise ValueError(f"{name} must be finite and > {low:g}, got {value!r}")
    K, N = len(task.obstacles), task.horizon
    lam, rho = (np.zeros((N, K)) if multipliers is None else np.array(multipliers, dtype=np.float64)), float(penalty)
    outer, total_iterations, result, sub = [], 0, None, None
    base = options or SolverOptions()
    start, load = time.perf_counter(), 0.0
    loose = {"tol_fun": max(base.tol_fun, intermediate_tol[0]), "tol_grad": max(base.tol_grad, intermediate_tol[1])}
    last_violation, best, stale = np.inf, None, 0
    for it in range(max_outer):
        final = last_violation <= 10 * tol or it == max_outer - 1  # ALTRO: loose inner solves until nearly feasible
        sub = problem.with_multipliers(lam, rho)
        overrides = option_overrides if final else option_overrides | loose
        if it > 0:   # the warm start of eq. (10) and the interior-point stages (w_e = 0) are for the first
            overrides = overrides | {"warm_start": False, "barrier": "off"}   # round; later ones go on from its plan
        result = solve(sub, U0=U0, T0=T0, options=options, **overrides)
        total_iterations += result.iterations
        load += result.load_time_s
        c = sub.constraint_values(result.X)
        violation = float(np.max(c))
        J = task.total_cost(result.X, result.U, result.T)
        outer.append({"penalty": rho, "violation": violation, "iterations": result.iterations, "final_tolerances": final,
                      "J": J, "converged": result.converged})
        if violation <= tol and final:   # the feasible plans so far: keep the best; stop at a converged one, or
            if best is None or J < best[0] - improvement_tol * abs(best[0]):  # after two feasible rounds without a
                # better J (lower by more than improvement_tol, relative)
                best, stale = (J, result, sub, violation), 0
            else:
                stale += 1
            if result.converged or stale >= 2:
                break
        lam = np.maximum(0.0, lam + rho * c)
        U0, T0 = result.U, result.T
        rho = min(rho * penalty_factor, penalty_max)
        last_violation = violation
    if best is not None:
        _, result, sub, _ = best
    assert result is not None and sub is not None
    violation = float(np.max(sub.constraint_values(result.X)))
    feasible = violation <= tol
    settled = stale >= 2   # two feasible rounds after the best one without lowering J by improvement_tol
    reason = (f"{result.reason}; augmented Lagrangian: {len(outer)} outer iterations, max violation {violation:.2e}"
              + ("" if feasible else f" > tol {tol:g}: NOT feasible")
              + (f"; J unchanged to {improvement_tol:g} (relative) over the last two feasible rounds"
                 if settled and not result.converged else ""))
    return dataclasses.replace(result, cost=task.total_cost(result.X, result.U, result.T), iterations=total_iterations,
                               converged=(result.converged or settled) and feasible, reason=reason, problem=sub,
                               violation=violation, outer=outer, load_time_s=load,
                               solve_time_s=time.perf_counter() - start - load)


def solve_state_barrier(problem: Problem, options: SolverOptions | None = None, weight: float = 1e-2,
                        factor: float = 0.1, weight_min: float = 1e-8, **option_overrides) -> SolveResult:
    """The alternative to `solve_constrained` (issue 15 asked for both, measured side by side): a log-barrier
    −μ·Σ log g(x_k) on every obstacle's clearance at the step states, μ lowered by `factor` from `weight`
    to `weight_min`, each stage warm-started from the last (box-QP iterations only after the first).

    Feasible-start phase: the barrier needs a first plan whose step states are all outside the obstacles.
    The solver's default guess (u_ref, τ_init) is tried first; if it passes through one, the plan that does
    not move (τ = 0 everywhere, so every step state is x_start) is. A start inside an obstacle raises
    ValueError. Returns the last stage's plan with eq. (9)'s cost, its violation (max −g over the step
    states: < 0 inside the barrier's domain), one `outer` record per stage, and in `problem.multipliers` the
    barrier's multiplier estimate μ/g (N, K) (carried_multipliers hands it to solve_constrained, which then
    stays in the plan's homotopy class)."""
    task = problem.task
    if not task.obstacles:
        return solve(problem, options=options, **option_overrides)
    clearance = task.clearances(task.x_start[None])[0]
    if np.any(clearance <= 0):
        raise ValueError(f"x_start is inside an obstacle (clearance {clearance.min():.3g} <= 0): no plan can start there")
    start = time.perf_counter()
    N = task.horizon
    U0 = np.tile(np.clip(task.u_ref, task.u_lower, task.u_upper), (N, 1))
    T0 = np.full(N, task.tau_init)
    sub = problem.with_state_barrier(weight)
    if not np.isfinite(sub.constraint_cost(sub.flow.rollout(task.x_start, U0, T0))):
        T0 = np.zeros(N)   # the plan that stays at x_start: feasible whenever the start is
    outer, total, load, result, mu, first = [], 0, 0.0, None, float(weight), True
    while True:
        sub = problem.with_state_barrier(mu)
        overrides = dict(option_overrides, tau_starts=()) | ({} if first else {"warm_start": False, "barrier": "off"})
        result = solve(sub, U0=U0, T0=T0, options=options, **overrides)
        total += result.iterations
        load += result.load_time_s
        violation = float(np.max(-task.clearances(result.X[1:])))
        outer.append({"weight": mu, "violation": violation, "iterations": result.iterations,
                      "J": task.total_cost(result.X, result.U, result.T), "converged": result.converged})
        U0, T0, first = result.U, result.T, False
        if mu <= weight_min * (1 + 1e-12):
            break
        mu = max(mu * factor, weight_min)
    assert result is not None
    violation = outer[-1]["violation"]
    sub = dataclasses.replace(sub, multipliers=mu / np.maximum(task.clearances(result.X[1:]), 1e-300))  # the
    reason = f"{result.reason}; state log-barrier: {len(outer)} stages down to weight {mu:g}, max −g {violation:.2e}"
    return dataclasses.replace(result, cost=task.total_cost(result.X, result.U, result.T), iterations=total,
                               converged=result.converged and violation <= 0, reason=reason, problem=sub,
                               violation=violation, outer=outer, load_time_s=load,
                               solve_time_s=time.perf_counter() - start - load)
