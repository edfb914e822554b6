"""The DDP backward pass over the augmented control û = [u, τ] (paper eqs. 5-7), numpy reference.

Feedback law δû = k + K·δx (Tassa's sign). Box bounds on δû come from the control box and the τ
trust region; each step's QP is solved by the projected-Newton box QP, warm-started from the
neighbouring step's solution. Rows of K for clamped dims are zero, and the value function uses the
full four-term update of eq. (7), which stays right when a control sits at a non-zero bound.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from planners.boxqp import HESSIAN_NOT_PD, _chol_solve, box_qp


@dataclasses.dataclass
class BackwardResult:
    """k (N, nu), K (N, nu, n), expected reduction terms dV = (Σ kᵀQ_û, Σ ½kᵀQ_ûû k), QP iterations.
    ok=False means the free block of Q_ûû + μI was not positive definite at step `failed_at`."""

    ok: bool
    k: np.ndarray
    K: np.ndarray
    dV: np.ndarray
    qp_iterations: int
    failed_at: int = -1
    Vx: np.ndarray | None = None  # (N+1, n) value gradients along the trajectory


def backward_pass(Fz: np.ndarray, Fzz: np.ndarray, lz: np.ndarray, lzz: np.ndarray, Vx_N: np.ndarray,
                  Vxx_N: np.ndarray, lower: np.ndarray, upper: np.ndarray, mu: float,
                  second_order: bool = True, reg: np.ndarray | None = None, scaled: bool = False) -> BackwardResult:
    """Shapes: Fz (N, n, nz), Fzz (N, n, nz, nz), lz (N, nz), lzz (N, nz, nz), lower/upper (N, nu).

    second_order=False drops V_x·F_zz (iLQR / Gauss-Newton). The regularization added to Q_ûû is
    μ·diag(reg) (default: ones), plus μ·|diag Q_ûû| if `scaled` (Marquardt's scaling).
    """
    N, n, nz = Fz.shape
    nu = nz - n
    k_all = np.zeros((N, nu))
    K_all = np.zeros((N, nu, n))
    dV = np.zeros(2)
    Vx, Vxx = Vx_N.copy(), Vxx_N.copy()
    Vx_all = np.zeros((N + 1, n))
    Vx_all[N] = Vx
    qp_iters = 0
    reg = np.ones(nu) if reg is None else np.asarray(reg, dtype=np.float64)
    for t in range(N - 1, -1, -1):
        Fzt = Fz[t]
        Qz = lz[t] + Fzt.T @ Vx
        Qzz = lzz[t] + Fzt.T @ Vxx @ Fzt
        if second_order:
            Qzz = Qzz + np.tensordot(Vx, Fzz[t], axes=1)
        Qx, Qu = Qz[:n], Qz[n:]
        Qxx, Qux, Quu = Qzz[:n, :n], Qzz[n:, :n], Qzz[n:, n:]
        Quu_reg = Quu + mu * np.diag(reg + (np.abs(np.diag(Quu)) if scaled else 0.0))
        x0 = k_all[t + 1] if t + 1 < N else np.zeros(nu)
        res = box_qp(Quu_reg, Qu, lower[t], upper[t], x0=x0)
        qp_iters += res.iterations
        if res.status == HESSIAN_NOT_PD:
            return BackwardResult(False, k_all, K_all, dV, qp_iters, failed_at=t)
        kk = res.x
        K = np.zeros((nu, n))
        if res.free.any():
            K[res.free] = -_chol_solve(res.chol, Qux[res.free])
        k_all[t], K_all[t] = kk, K
        dV += (kk @ Qu, 0.5 * kk @ Quu @ kk)
        # eq. (7), all four terms
        Vx = Qx + K.T @ Quu @ kk + K.T @ Qu + Qux.T @ kk
        Vxx = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        Vxx = 0.5 * (Vxx + Vxx.T)
        Vx_all[t] = Vx
    return BackwardResult(True, k_all, K_all, dV, qp_iters, Vx=Vx_all)
