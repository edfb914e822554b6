"""Compiled (numba) twins of the box QP and the backward pass, for speed; the numpy versions in
`planners.boxqp` and `planners.backward` are the readable references the tests compare against.

Same algorithm line by line, written with explicit loops and a hand-rolled Cholesky for the tiny
(m+1)-dimensional blocks. Compiled once and cached to disk by numba (`cache=True`).
"""
from __future__ import annotations

import numpy as np
from numba import njit

_ARMIJO, _STEP_DEC, _MIN_STEP, _MIN_GRAD, _MIN_REL_IMPROVE, _MAX_ITER = 0.1, 0.6, 1e-22, 1e-8, 1e-8, 100


@njit(cache=True)
def _cholesky(A, idx, L):
    """Cholesky of A[idx][:, idx] into L[:f, :f]; False if not positive definite."""
    f = idx.size
    for i in range(f):
        for j in range(i + 1):
            s = A[idx[i], idx[j]]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            if i == j:
                if s <= 0.0 or not np.isfinite(s):
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    return True


@njit(cache=True)
def _chol_solve(L, f, b):
    y = np.empty(f)
    for i in range(f):
        s = b[i]
        for p in range(i):
            s -= L[i, p] * y[p]
        y[i] = s / L[i, i]
    for i in range(f - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, f):
            s -= L[p, i] * y[p]
        y[i] = s / L[i, i]
    return y


@njit(cache=True)
def _qp_value(H, g, x):
    return x @ g + 0.5 * (x @ (H @ x))


@njit(cache=True)
def box_qp_nb(H, g, lower, upper, x0):
    """Returns (x, free mask, L (lower factor of the free block, top-left), n_free, status, iterations)."""
    n = g.size
    x = np.minimum(np.maximum(x0, lower), upper)
    value = _qp_value(H, g, x)
    old_value = 0.0
    free = np.ones(n, dtype=np.bool_)
    L = np.zeros((n, n))
    have_chol = False
    status = 1
    it = 0
    nf = 0
    for it in range(1, _MAX_ITER + 1):
        if it > 1 and (old_value - value) < _MIN_REL_IMPROVE * abs(old_value):
            status = 4
            break
        old_value = value
        grad = g + H @ x
        new_free = np.empty(n, dtype=np.bool_)
        for i in range(n):
            new_free[i] = not ((x[i] <= lower[i] and grad[i] > 0) or (x[i] >= upper[i] and grad[i] < 0))
        if not new_free.any():
            free[:] = new_free
            nf = 0
            status = 6
            break
        changed = not have_chol
        for i in range(n):
            if new_free[i] != free[i]:
                changed = True
        if changed:
            idx = np.nonzero(new_free)[0]
            L[:, :] = 0.0
            if not _cholesky(H, idx, L):
                return x, new_free, L, idx.size, -1, it
            have_chol = True
        free[:] = new_free
        idx = np.nonzero(free)[0]
        nf = idx.size
        gn = 0.0
        for i in idx:
            gn += grad[i] * grad[i]
        if np.sqrt(gn) < _MIN_GRAD:
            status = 5
            break
        xc0 = x.copy()
        for i in range(n):
            if free[i]:
                xc0[i] = 0.0
        grad_clamped = g + H @ xc0
        sol = _chol_solve(L, nf, grad_clamped[idx])
        search = np.zeros(n)
        for a in range(nf):
            search[idx[a]] = -sol[a] - x[idx[a]]
        sdotg = search @ grad
        if sdotg >= 0:
            status = 0
            break
        step = 1.0
        xc = np.minimum(np.maximum(x + step * search, lower), upper)
        vc = _qp_value(H, g, xc)
        small = False
        while (vc - value) / (step * sdotg) < _ARMIJO:
            step *= _STEP_DEC
            xc = np.minimum(np.maximum(x + step * search, lower), upper)
            vc = _qp_value(H, g, xc)
            if step < _MIN_STEP:
                small = True
                break
        if small:
            status = 2
            break
        x = xc
        value = vc
    return x, free, L, nf, status, it


@njit(cache=True)
def backward_pass_nb(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu, second_order, reg_u):
    """Returns (ok, k, K, dV, qp_iterations, failed_at, Vx_all); see planners.backward.backward_pass."""
    N, n, nz = Fz.shape
    nu = nz - n
    k_all = np.zeros((N, nu))
    K_all = np.zeros((N, nu, n))
    dV = np.zeros(2)
    Vx = Vx_N.copy()
    Vxx = Vxx_N.copy()
    Vx_all = np.zeros((N + 1, n))
    Vx_all[N] = Vx
    qp_iters = 0
    for t in range(N - 1, -1, -1):
        Ft = Fz[t]
        Qz = lz[t] + Ft.T @ Vx
        Qzz = lzz[t] + Ft.T @ (Vxx @ Ft)
        if second_order:
            for i in range(n):
                vi = Vx[i]
                if vi != 0.0:
                    Qzz += vi * Fzz[t, i]
        Qx = Qz[:n].copy()
        Qu = Qz[n:].copy()
        Qxx = Qzz[:n, :n].copy()
        Qux = Qzz[n:, :n].copy()
        Quu = Qzz[n:, n:].copy()
        Quu_reg = Quu.copy()
        for j in range(nu - 1):
            Quu_reg[j, j] += mu * reg_u
        Quu_reg[nu - 1, nu - 1] += mu
        x0 = k_all[t + 1].copy() if t + 1 < N else np.zeros(nu)
        kk, free, L, nf, status, iters = box_qp_nb(Quu_reg, Qu, lower[t], upper[t], x0)
        qp_iters += iters
        if status == -1:
            return False, k_all, K_all, dV, qp_iters, t, Vx_all
        K = np.zeros((nu, n))
        if nf > 0:
            idx = np.nonzero(free)[0]
            for c in range(n):
                col = np.empty(nf)
                for a in range(nf):
                    col[a] = Qux[idx[a], c]
                sol = _chol_solve(L, nf, col)
                for a in range(nf):
                    K[idx[a], c] = -sol[a]
        k_all[t] = kk
        K_all[t] = K
        dV[0] += kk @ Qu
        dV[1] += 0.5 * (kk @ (Quu @ kk))
        Vx = Qx + K.T @ (Quu @ kk) + K.T @ Qu + Qux.T @ kk
        Vxx = Qxx + K.T @ (Quu @ K) + K.T @ Qux + Qux.T @ K
        Vxx = 0.5 * (Vxx + Vxx.T)
        Vx_all[t] = Vx
    return True, k_all, K_all, dV, qp_iters, -1, Vx_all
