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
    lz, _ = problem.stage_derivatives(U, T)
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
