"""Projected-Newton box QP (Tassa, Mansard & Todorov, ICRA 2014, Alg. 3 and their reference boxQP).

    minimize ½·xᵀHx + gᵀx  subject to  lower ≤ x ≤ upper

Newton steps on the free set (Cholesky of the free block), projection onto the box, an Armijo
sufficient-decrease line search. Used by the DDP backward pass for the augmented control [u, τ].
"""
from __future__ import annotations

import dataclasses

import numpy as np

# result codes
HESSIAN_NOT_PD = -1
NO_DESCENT = 0
MAX_ITER = 1
SMALL_STEP = 2
SMALL_IMPROVEMENT = 4
SMALL_GRADIENT = 5
ALL_CLAMPED = 6


@dataclasses.dataclass
class BoxQPResult:
    """x: minimizer; free: boolean mask of unclamped dims; chol: lower Cholesky factor of H[free, free]
    (None if no dim is free); status: one of the codes above; iterations."""

    x: np.ndarray
    free: np.ndarray
    chol: np.ndarray | None
    status: int
    iterations: int


def box_qp(H: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, x0: np.ndarray | None = None,
           max_iter: int = 100, min_grad: float = 1e-8, min_rel_improve: float = 1e-8, step_dec: float = 0.6,
           min_step: float = 1e-22, armijo: float = 0.1) -> BoxQPResult:
    """Solve the box QP from x0 (clamped into the box); a non-PD free block returns status −1."""
    n = g.size
    if np.any(lower > upper):
        raise ValueError(f"box_qp: infeasible bounds lower={lower}, upper={upper}")
    x = np.clip(np.zeros(n) if x0 is None else x0, lower, upper)
    value = x @ g + 0.5 * x @ H @ x
    old_value = 0.0
    free = np.ones(n, dtype=bool)
    chol = None
    status = MAX_ITER
    it = 0
    for it in range(1, max_iter + 1):
        if it > 1 and (old_value - value) < min_rel_improve * abs(old_value):
            status = SMALL_IMPROVEMENT
            break
        old_value = value
        grad = g + H @ x
        clamped = ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))
        new_free = ~clamped
        if not new_free.any():
            free, chol, status = new_free, None, ALL_CLAMPED
            break
        if chol is None or np.any(new_free != free):
            try:
                chol = np.linalg.cholesky(H[np.ix_(new_free, new_free)])
            except np.linalg.LinAlgError:
                return BoxQPResult(x, new_free, None, HESSIAN_NOT_PD, it)
        free = new_free
        if np.linalg.norm(grad[free]) < min_grad:
            status = SMALL_GRADIENT
            break
        # Newton step on the free dims with the clamped dims held where they are
        grad_clamped = g + H @ (x * clamped)
        search = np.zeros(n)
        search[free] = -_chol_solve(chol, grad_clamped[free]) - x[free]
        sdotg = search @ grad
        if sdotg >= 0:
            status = NO_DESCENT
            break
        step = 1.0
        xc = np.clip(x + step * search, lower, upper)
        vc = xc @ g + 0.5 * xc @ H @ xc
        while (vc - value) / (step * sdotg) < armijo:  # sufficient decrease: vc ≤ value + armijo·step·sdotg
            step *= step_dec
            xc = np.clip(x + step * search, lower, upper)
            vc = xc @ g + 0.5 * xc @ H @ xc
            if step < min_step:
                status = SMALL_STEP
                break
        if status == SMALL_STEP:
            break
        x, value = xc, vc
    return BoxQPResult(x, free, chol, status, it)


def _chol_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    from scipy.linalg import solve_triangular

    y = solve_triangular(L, b, lower=True)
    return solve_triangular(L.T, y, lower=False)
