"""First-order optimality of a plan: the exact gradient of J and a projected-gradient (KKT) residual.

DDP's own stopping tests (expected reduction, size of the feedforward step) depend on the
regularization: with μ large they pass far from a minimum, and at w_e = 0, where μ stays large, they
rarely pass at a minimum. The residual here does not depend on the solver's state. It is the
box-constrained first-order condition of the discretized problem in û = [u, τ] over the true bounds
(control box, 0 ≤ τ ≤ τ_max; not the per-iteration trust region): the projected gradient (∂J/∂û_j,
or 0 where it pushes against the bound û_j sits on), made dimensionless as the relative change of J
per full box width, max_{t,j} |pg_tj|·(hi_j − lo_j)/|J|. Zero exactly at a KKT point.
"""
from __future__ import annotations

import numpy as np

from planners.problem import Problem


def cost_gradient(problem: Problem, U: np.ndarray, T: np.ndarray, X: np.ndarray | None = None) -> np.ndarray:
    """∂J/∂û_t for every step, shape (N, m+1), by the adjoint recursion λ_t = l_x + F_xᵀλ_{t+1}
    (not DDP's V_x, which includes the feedback terms of eq. 7)."""
    task, n = problem.task, problem.n
    if X is None:
        X = problem.flow.rollout(task.x_start, U, T)
    _, Fz, _ = problem.flow.derivatives(X[:-1], U, T)
    lz, _ = problem.stage_derivatives(U, T, X)
    lam, _ = problem.terminal_derivatives(X[-1])
    G = np.empty((len(T), problem.m + 1))
    for t in range(len(T) - 1, -1, -1):
        G[t] = lz[t, n:] + Fz[t, :, n:].T @ lam
        lam = lz[t, :n] + Fz[t, :, :n].T @ lam
    return G


def kkt_residual(problem: Problem, U: np.ndarray, T: np.ndarray, X: np.ndarray | None = None) -> float:
    """max_{t,j} |projected ∂J/∂û_tj|·(box width_j)/|J|; τ is excluded when the problem holds τ fixed
    (the warm start of eq. 10). A bound counts as active only when û sits exactly on it (the solver
    clamps exactly)."""
    task = problem.task
    lo = np.r_[task.u_lower, 0.0]
    hi = np.r_[task.u_upper, task.tau_max]
    Uh = np.concatenate([U, T[:, None]], axis=1)
    X = problem.flow.rollout(task.x_start, U, T) if X is None else X
    G = cost_gradient(problem, U, T, X)
    pg = np.where(((Uh <= lo) & (G > 0)) | ((Uh >= hi) & (G < 0)), 0.0, G)
    r = np.abs(pg) * (hi - lo) / max(abs(problem.cost(X, U, T)), 1e-300)
    if problem.warm_start:
        r = r[:, :-1]
    return float(r.max())


def descent_probe(problem: Problem, U: np.ndarray, T: np.ndarray, X: np.ndarray | None = None,
                  sizes: np.ndarray = np.logspace(-1, -9, 17)) -> float:
    """The best relative decrease of J found along the projected-gradient direction: û moves by
    σ·d·width with d = −pg·width / max|pg·width| (steepest descent in box-normalized coordinates, largest
    entry one box width), for each σ in `sizes`, clamped to the box, rule (11) applied to τ. 0 when no
    such step lowers J. A first-order check that does not depend on the solver's state: at a plan where
    DDP stalls with a large regularization it tells a minimum (≈ 0) from a plan with a descent direction
    DDP does not take."""
    task = problem.task
    lo, hi = np.r_[task.u_lower, 0.0], np.r_[task.u_upper, task.tau_max]
    width = hi - lo
    X = problem.flow.rollout(task.x_start, U, T) if X is None else X
    G = cost_gradient(problem, U, T, X)
    Uh = np.concatenate([U, T[:, None]], axis=1)
    pg = np.where(((Uh <= lo) & (G > 0)) | ((Uh >= hi) & (G < 0)), 0.0, G)
    scale = float(np.max(np.abs(pg * width)))
    if problem.warm_start or scale == 0.0:
        return 0.0
    d = -pg * width / scale
    J = problem.cost(X, U, T)
    best = 0.0
    for s in sizes:
        trial = np.clip(Uh + s * d * width, lo, hi)
        Un, Tn = trial[:, :-1], task.apply_tau_rule(trial[:, -1])
        Jn = problem.cost(problem.flow.rollout(task.x_start, Un, Tn), Un, Tn)
        if np.isfinite(Jn):
            best = max(best, (J - Jn) / max(abs(J), 1e-300))
    return float(best)


def integration_error(problem: Problem, U: np.ndarray, T: np.ndarray, X: np.ndarray | None = None,
                      substeps: int = 16) -> float:
    """How far the plan's end state is from where the dynamics really take it: ‖x_N − x̃_N‖, with x̃ the
    rollout of the same controls with every step split into `substeps` equal sub-steps of the same
    order-p Taylor flow (its error shrinks as substeps^−p, so x̃ is the exact flow to far below the
    plan's own error). The discretized problem of eq. (9) is what the solver (and the NLP reference)
    optimize; where τ_max is long for the system's speed, an optimum can exploit the truncation of the
    Taylor step (measured: the planar quadrotor's minimum-time NLP optimum ends 0.29 m from its target
    under the exact flow, 8e-5 under the Taylor step). A value large against the terminal error says
    the plan's J is not the physical one: lower τ_max (and raise N) or raise the flow's order."""
    X = problem.flow.rollout(problem.task.x_start, U, T) if X is None else X
    return float(np.linalg.norm(substepped_rollout(problem, U, T, substeps)[-1] - X[-1]))


def substepped_rollout(problem: Problem, U: np.ndarray, T: np.ndarray, substeps: int = 16) -> np.ndarray:
    """The states (N+1, n) at the plan's step boundaries when every step of (U, T) is split into `substeps`
    equal sub-steps of the same flow: the (near-)exact trajectory of the plan's controls (integration_error)."""
    Uf = np.repeat(np.asarray(U, dtype=np.float64), substeps, axis=0)
    Tf = np.repeat(np.asarray(T, dtype=np.float64) / substeps, substeps)
    return problem.flow.rollout(problem.task.x_start, Uf, Tf)[::substeps]
