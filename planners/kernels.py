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
def _chol_solve_into(L, f, b, y):
    """y[:f] = (L Lᵀ)⁻¹ b[:f]; y may be b."""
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


@njit(cache=True)
def _qp_value(H, g, x, hx):
    """xᵀg + ½ xᵀHx (hx is scratch)."""
    n = g.size
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += H[i, j] * x[j]
        hx[i] = s
    a = 0.0
    b = 0.0
    for i in range(n):
        a += x[i] * g[i]
        b += x[i] * hx[i]
    return a + 0.5 * b


@njit(cache=True)
def _clip_step(x, step, search, lower, upper, out):
    for i in range(x.size):
        v = x[i] + step * search[i]
        out[i] = min(max(v, lower[i]), upper[i])


@njit(cache=True)
def _box_qp_core(H, g, lower, upper, x, free, L, idx, ws, newfree):
    """The projected-Newton box QP on preallocated arrays (no allocation per call): x holds the warm
    start on entry and the solution on exit, free the free set, L[:nf, :nf] the factor of its block,
    idx[:nf] its indices; ws is (5, n) scratch. Returns (n_free, status, iterations)."""
    n = g.size
    grad, xc, search, hx, rhs = ws[0], ws[1], ws[2], ws[3], ws[4]
    for i in range(n):
        x[i] = min(max(x[i], lower[i]), upper[i])
        free[i] = True
    value = _qp_value(H, g, x, hx)
    old_value = 0.0
    have_chol = False
    status = 1
    it = 0
    nf = 0
    for it in range(1, _MAX_ITER + 1):
        if it > 1 and (old_value - value) < _MIN_REL_IMPROVE * abs(old_value):
            status = 4
            break
        old_value = value
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += H[i, j] * x[j]
            grad[i] = g[i] + s
        any_free = False
        changed = not have_chol
        for i in range(n):
            newfree[i] = not ((x[i] <= lower[i] and grad[i] > 0) or (x[i] >= upper[i] and grad[i] < 0))
            any_free = any_free or newfree[i]
            if newfree[i] != free[i]:
                changed = True
        if not any_free:
            for i in range(n):
                free[i] = False
            nf = 0
            status = 6
            break
        if changed:
            f = 0
            for i in range(n):
                if newfree[i]:
                    idx[f] = i
                    f += 1
            L[:, :] = 0.0
            if not _cholesky(H, idx[:f], L):
                for i in range(n):
                    free[i] = newfree[i]
                return f, -1, it
            have_chol = True
        nf = 0
        for i in range(n):
            free[i] = newfree[i]
            if free[i]:
                idx[nf] = i
                nf += 1
        gn = 0.0
        for a in range(nf):
            gn += grad[idx[a]] * grad[idx[a]]
        if np.sqrt(gn) < _MIN_GRAD:
            status = 5
            break
        # Newton step on the free set with the clamped dims held: H_ff·x_f = −(g + H·x_clamped)_f
        for a in range(nf):
            i = idx[a]
            s = 0.0
            for j in range(n):
                if not free[j]:
                    s += H[i, j] * x[j]
            rhs[a] = g[i] + s
        _chol_solve_into(L, nf, rhs, rhs)
        for i in range(n):
            search[i] = 0.0
        for a in range(nf):
            search[idx[a]] = -rhs[a] - x[idx[a]]
        sdotg = 0.0
        for i in range(n):
            sdotg += search[i] * grad[i]
        if sdotg >= 0:
            status = 0
            break
        step = 1.0
        _clip_step(x, step, search, lower, upper, xc)
        vc = _qp_value(H, g, xc, hx)
        small = False
        while (vc - value) / (step * sdotg) < _ARMIJO:
            step *= _STEP_DEC
            _clip_step(x, step, search, lower, upper, xc)
            vc = _qp_value(H, g, xc, hx)
            if step < _MIN_STEP:
                small = True
                break
        if small:
            status = 2
            break
        for i in range(n):
            x[i] = xc[i]
        value = vc
    return nf, status, it


@njit(cache=True)
def box_qp_nb(H, g, lower, upper, x0):
    """Returns (x, free mask, L (lower factor of the free block, top-left), n_free, status, iterations)."""
    n = g.size
    x = x0.copy()
    free = np.ones(n, dtype=np.bool_)
    L = np.zeros((n, n))
    idx = np.zeros(n, dtype=np.int64)
    nf, status, it = _box_qp_core(H, g, lower, upper, x, free, L, idx, np.empty((5, n)), np.empty(n, dtype=np.bool_))
    return x, free, L, nf, status, it


@njit(cache=True)
def backward_pass_nb(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu, second_order, reg, scaled):
    """Returns (ok, k, K, dV, qp_iterations, failed_at, Vx_all); see planners.backward.backward_pass.

    Explicit loops on arrays allocated once per pass: for these tiny blocks (n ≤ 12, m+1 ≤ 5) calls
    into BLAS and temporary arrays cost more than the arithmetic. Q_zz and V_xx are built as upper
    triangles and mirrored (both are symmetric: l_zz, V_xx and every F_zz[i] are)."""
    N, n, nz = Fz.shape
    nu = nz - n
    k_all = np.zeros((N, nu))
    K_all = np.zeros((N, nu, n))
    dV = np.zeros(2)
    Vx = Vx_N.copy()
    Vxx = Vxx_N.copy()
    Vx_all = np.zeros((N + 1, n))
    Vx_all[N] = Vx
    Qz = np.empty(nz)
    Qzz = np.empty((nz, nz))
    W = np.empty((n, nz))
    Qu = np.empty(nu)
    Quu_reg = np.empty((nu, nu))
    x = np.zeros(nu)
    free = np.ones(nu, dtype=np.bool_)
    newfree = np.ones(nu, dtype=np.bool_)
    L = np.zeros((nu, nu))
    idx = np.zeros(nu, dtype=np.int64)
    ws = np.empty((5, nu))
    col = np.empty(nu)
    K = np.zeros((nu, n))
    Quuk = np.empty(nu)
    QuuK = np.empty((nu, n))
    qp_iters = 0
    for t in range(N - 1, -1, -1):
        for a in range(nz):
            s = 0.0
            for i in range(n):
                s += Fz[t, i, a] * Vx[i]
            Qz[a] = lz[t, a] + s
        for i in range(n):
            for b in range(nz):
                s = 0.0
                for j in range(n):
                    s += Vxx[i, j] * Fz[t, j, b]
                W[i, b] = s
        for a in range(nz):
            for b in range(a, nz):
                s = 0.0
                for i in range(n):
                    s += Fz[t, i, a] * W[i, b]
                if second_order:
                    for i in range(n):
                        s += Vx[i] * Fzz[t, i, a, b]
                Qzz[a, b] = lzz[t, a, b] + s
                Qzz[b, a] = Qzz[a, b]
        for j in range(nu):
            Qu[j] = Qz[n + j]
            for l_ in range(nu):
                Quu_reg[j, l_] = Qzz[n + j, n + l_]
        for j in range(nu):  # μ·(reg + |diag Q_ûû| if scaled)
            Quu_reg[j, j] += mu * (reg[j] + (abs(Qzz[n + j, n + j]) if scaled else 0.0))
        for j in range(nu):  # warm start from the later step's solution
            x[j] = k_all[t + 1, j] if t + 1 < N else 0.0
        nf, status, iters = _box_qp_core(Quu_reg, Qu, lower[t], upper[t], x, free, L, idx, ws, newfree)
        qp_iters += iters
        if status == -1:
            return False, k_all, K_all, dV, qp_iters, t, Vx_all
        for j in range(nu):
            for c in range(n):
                K[j, c] = 0.0
        for c in range(n):  # K_free = −Q_ff⁻¹ Q_ux,f; clamped rows stay zero
            for a in range(nf):
                col[a] = Qzz[n + idx[a], c]
            _chol_solve_into(L, nf, col, col)
            for a in range(nf):
                K[idx[a], c] = -col[a]
        for j in range(nu):
            k_all[t, j] = x[j]
            for c in range(n):
                K_all[t, j, c] = K[j, c]
        # expected reduction and eq. (7), all four terms, with the unregularized Q_uu
        for j in range(nu):
            s = 0.0
            for l_ in range(nu):
                s += Qzz[n + j, n + l_] * x[l_]
            Quuk[j] = s
            for c in range(n):
                s = 0.0
                for l_ in range(nu):
                    s += Qzz[n + j, n + l_] * K[l_, c]
                QuuK[j, c] = s
        a0 = 0.0
        a1 = 0.0
        for j in range(nu):
            a0 += x[j] * Qu[j]
            a1 += x[j] * Quuk[j]
        dV[0] += a0
        dV[1] += 0.5 * a1
        for i in range(n):
            s = 0.0
            for j in range(nu):
                s += K[j, i] * (Quuk[j] + Qu[j]) + Qzz[n + j, i] * x[j]
            Vx[i] = Qz[i] + s
        for i in range(n):
            for c in range(i, n):
                s = 0.0
                for j in range(nu):
                    s += K[j, i] * (QuuK[j, c] + Qzz[n + j, c]) + Qzz[n + j, i] * K[j, c]
                Vxx[i, c] = Qzz[i, c] + s
                Vxx[c, i] = Vxx[i, c]
        Vx_all[t] = Vx
    return True, k_all, K_all, dV, qp_iters, -1, Vx_all


@njit(cache=True)
def cost_nb(X, U, T, u_ref, x_target, w_e, w_t, w_f):
    """J of eq. (9) (bo_ddp_gym.tasks.Task.total_cost, the reference): Σ w_e·(u − u_ref)ᵀ(u − u_ref)·τ + w_t·τ
    + w_f·‖x_N − x_target‖², summed in one loop (equal to the reference to round-off, not bit for bit)."""
    N, m = U.shape
    n = X.shape[1]
    total = 0.0
    for t in range(N):
        e = 0.0
        for j in range(m):
            d = U[t, j] - u_ref[j]
            e += d * d
        total += w_e * e * T[t] + w_t * T[t]
    f = 0.0
    for i in range(n):
        d = X[N, i] - x_target[i]
        f += d * d
    return total + w_f * f


_WARM = False


def warm_up() -> float:
    """Load the solver's kernels from numba's cache (compiling them on a miss) by calling them on a one-step
    problem with the argument types the solver uses; returns the seconds it took, 0.0 once done in this process.
    The solver calls it before its clock starts, so SolveResult.solve_time_s is the solve alone."""
    global _WARM
    if _WARM:
        return 0.0
    import time

    t0 = time.perf_counter()
    n, nu = 1, 2
    Fz = np.zeros((1, n, n + nu))
    Fz[0, 0, 0] = 1.0
    lzz = np.zeros((1, n + nu, n + nu))
    lzz[0, n:, n:] = np.eye(nu)
    backward_pass_nb(Fz, np.zeros((1, n, n + nu, n + nu)), np.zeros((1, n + nu)), lzz, np.zeros(n), np.eye(n),
                     -np.ones((1, nu)), np.ones((1, nu)), 1.0, True, np.ones(nu), False)
    cost_nb(np.zeros((2, n)), np.zeros((1, nu - 1)), np.zeros(1), np.zeros(nu - 1), np.zeros(n), 1.0, 1.0, 1.0)
    _WARM = True
    return time.perf_counter() - t0
