"""TaylorFlow: the paper's Taylor-series flow (Sec. IV) with its exact Jacobian and Hessian."""
from __future__ import annotations

import numpy as np

from bo_ddp_gym.integrators.build import load_or_build
from bo_ddp_gym.integrators.inputs import as_batch, as_sequence
from bo_ddp_gym.models.base import DynamicsModel

BACKENDS = ("auto", "c", "numpy")
MAX_ORDER = 8  # the symbolic work grows steeply with p (order 20 runs for minutes); the paper uses p = 4


class TaylorFlow:
    """F(x, u, τ) = Σ_{q=0}^{p} τ^q/q!·Ψ_q(x, u), eq. (14), with u held over the step.

    `derivatives` returns the exact first and second derivatives of this truncated polynomial with
    respect to z = [x, u, τ] (Sec. IV-B), so they are exact for the map a planner optimizes.
    The symbolic work is done once per (model, parameters, order) and cached on disk.

    backend: 'c' (compiled kernel, the fast path), 'numpy' (the generated numpy reference) or
    'auto' (C when a compiler is available). control_features: generate the code in the model's
    control features v(u) when it has them (`DynamicsModel.control_features`) and apply the chain
    rule numerically; False differentiates in u directly (same numbers to round-off, slower).
    """

    def __init__(self, model: DynamicsModel, order: int = 4, backend: str = "auto",
                 control_features: bool = True) -> None:
        if not isinstance(order, (int, np.integer)) or isinstance(order, bool) or not 1 <= order <= MAX_ORDER:
            raise ValueError(f"order must be an integer in 1..{MAX_ORDER}, got {order!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.model = model
        self.order = int(order)
        self.n, self.m = model.n, model.m
        self.nz = self.n + self.m + 1
        code = load_or_build(model, self.order, compiled=backend != "numpy", features=control_features)
        if backend == "c" and code.lib is None:
            raise RuntimeError("backend='c' requested but the C kernel could not be built")
        self._code = code
        self._lib = code.lib
        self.backend = "c" if code.lib is not None else "numpy"
        self.built_now = code.built
        self.control_features = bool(control_features)

    def __repr__(self) -> str:
        return f"TaylorFlow({self.model!r}, order={self.order}, backend={self.backend!r})"

    def __reduce__(self):
        return (type(self), (self.model, self.order, self.backend, self.control_features))

    # --- the flow ------------------------------------------------------------------------
    def step(self, x, u, tau) -> np.ndarray:
        """x_next = F(x, u, τ); x (n,) or (K, n), u (m,) or (K, m), τ scalar or (K,)."""
        x, u, tau, batched = as_batch(x, u, tau, self.n, self.m)
        out = self._step_checked(x, u, tau)
        return out if batched else out[0]

    def _step_checked(self, x: np.ndarray, u: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The flow on already validated contiguous float64 arrays x (K, n), u (K, m), τ (K,)."""
        K = x.shape[0]
        if self._lib is not None:
            x, u, tau = (np.ascontiguousarray(a) for a in (x, u, tau))
            out = np.empty((K, self.n))
            self._lib.boddp_step(K, x.ctypes.data, u.ctypes.data, tau.ctypes.data, out.ctypes.data)
            return out
        return self._step_numpy(x, u, tau)

    def _columns(self, x: np.ndarray, u: np.ndarray) -> list:
        """The columns of ξ = [x, u], or [x, v(u)] with control features."""
        us = [u[:, j] for j in range(self.m)]
        if self._code.py.N_FEATURES:
            us = [np.broadcast_to(v, u.shape[:1]) for v in self._code.py.control_features(*us)]
        return [x[:, i] for i in range(self.n)] + us

    def _step_numpy(self, x: np.ndarray, u: np.ndarray, tau: np.ndarray) -> np.ndarray:
        K, n, p = x.shape[0], self.n, self.order
        terms = self._code.py.flow_terms(*self._columns(x, u))
        out = x.copy()
        coeff = np.ones(K)
        for q in range(1, p + 1):
            coeff = coeff * tau / q
            for i in range(n):
                out[:, i] += coeff * terms[(q - 1) * n + i]
        return out

    def rollout(self, x0, U, T) -> np.ndarray:
        """States X (N+1, n) from x0 (n,) under controls U (N, m) and steps T (N,)."""
        x0, U, T = as_sequence(x0, U, T, self.n, self.m)
        N = U.shape[0]
        X = np.empty((N + 1, self.n))
        if self._lib is not None:
            self._lib.boddp_rollout(N, x0.ctypes.data, U.ctypes.data, T.ctypes.data, X.ctypes.data)
            return X
        X[0] = x0
        for k in range(N):
            X[k + 1] = self._step_numpy(X[k : k + 1], U[k : k + 1], T[k : k + 1])[0]
        return X

    def forward_pass(self, x0, X, U, T, k, K, alpha, u_lower, u_upper, tau_lower, tau_upper, tau_min):
        """One DDP forward pass in compiled code (see planners.forward for the reference and the law);
        returns None when only the numpy backend is available."""
        run = self.bound_forward_pass(x0, X, U, T, k, K, u_lower, u_upper, tau_lower, tau_upper, tau_min)
        return None if run is None else run(alpha)

    def bound_forward_pass(self, x0, X, U, T, k, K, u_lower, u_upper, tau_lower, tau_upper, tau_min):
        """forward_pass with everything but α fixed: returns `run(alpha) -> (Xn, Un, Tn)` for a line search, the
        inputs converted and their addresses taken once (a line search of 11 step sizes paid that 11 times) and
        the outputs allocated once — each call overwrites the arrays the previous call returned, so a caller
        keeps only the last (accepted) result. None when only the numpy backend is available."""
        if self._lib is None:
            return None
        N = U.shape[0]
        c = np.ascontiguousarray
        keep = [c(a, dtype=np.float64) for a in (x0, X, U, T, k, K, u_lower, u_upper, tau_lower, tau_upper)]
        ptr = [a.ctypes.data for a in keep]
        Xn, Un, Tn = np.empty_like(keep[1]), np.empty_like(keep[2]), np.empty_like(keep[3])
        out = (Xn.ctypes.data, Un.ctypes.data, Tn.ctypes.data)
        call, tau_min = self._lib.boddp_forward, float(tau_min)

        def run(alpha: float):
            _ = keep  # the converted inputs must outlive the addresses taken from them
            call(N, *ptr[:6], float(alpha), *ptr[6:], tau_min, *out)
            return Xn, Un, Tn

        return run

    # --- derivatives ---------------------------------------------------------------------
    def derivatives(self, x, u, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, F_z, F_zz) with z = [x, u, τ]: shapes (K, n), (K, n, nz), (K, n, nz, nz), nz = n+m+1.

        A single point (no batch axis) gives arrays without the batch axis.
        """
        x, u, tau, batched = as_batch(x, u, tau, self.n, self.m)
        if self._lib is not None:
            F, Fz, Fzz = self._derivatives_c(x, u, tau)
        else:
            F, Fz, Fzz = self._derivatives_numpy(x, u, tau)
        if not (np.isfinite(F).all() and np.isfinite(Fz).all()):
            k = int(np.argmin(np.isfinite(F).all(axis=1) & np.isfinite(Fz).all(axis=(1, 2))))
            raise ValueError(f"{self.model.name}: the flow or its derivatives are not finite at x = {x[k]}, u = {u[k]}, "
                             f"tau = {tau[k]:g} (batch row {k}): the vector field is not differentiable there "
                             "(e.g. sqrt or log at 0, a division by 0)")
        if batched:
            return F, Fz, Fzz
        return F[0], Fz[0], Fzz[0]

    def _derivatives_c(self, x, u, tau):
        K, n, nz = x.shape[0], self.n, self.nz
        x, u, tau = (np.ascontiguousarray(a) for a in (x, u, tau))
        F = np.empty((K, n))
        Fz = np.empty((K, n, nz))  # the kernel writes every entry, zeros included
        Fzz = np.empty((K, n, nz, nz))
        self._lib.boddp_derivatives(K, x.ctypes.data, u.ctypes.data, tau.ctypes.data,
                                    F.ctypes.data, Fz.ctypes.data, Fzz.ctypes.data)
        return F, Fz, Fzz

    def _derivatives_numpy(self, x, u, tau):
        """Reference assembly of Sec. IV-B: with c_q = τ^q/q!,
        F = x + Σ c_q Ψ_q,  F_ξ = I + Σ c_q J(Ψ_q),  F_τ = Σ c_{q-1} Ψ_q,
        F_ξξ = Σ c_q H(Ψ_q),  F_ξτ = Σ c_{q-1} J(Ψ_q),  F_ττ = Σ c_{q-2} Ψ_q.
        With control features ξ = [x, v(u)], followed by the chain rule to z = [x, u, τ]."""
        py = self._code.py
        K, n, p = x.shape[0], self.n, self.order
        nzf = n + (py.N_FEATURES or self.m) + 1
        t = nzf - 1
        c = [np.ones(K)]
        for q in range(1, p + 1):
            c.append(c[-1] * tau / q)
        values = py.derivative_terms(*self._columns(x, u))
        F = x.copy()
        Fz = np.zeros((K, n, nzf))
        Fzz = np.zeros((K, n, nzf, nzf))
        Fz[:, np.arange(n), np.arange(n)] = 1.0
        for key, v in zip(py.DERIV_OUTPUTS, values):
            kind, q = key[0], key[1]
            if kind == "psi":
                i = key[2]
                F[:, i] += c[q] * v
                Fz[:, i, t] += c[q - 1] * v
                if q >= 2:
                    Fzz[:, i, t, t] += c[q - 2] * v
            elif kind == "jac":
                _, _, i, a = key
                Fz[:, i, a] += c[q] * v
                Fzz[:, i, a, t] += c[q - 1] * v
                Fzz[:, i, t, a] += c[q - 1] * v
            else:
                _, _, i, a, b = key
                Fzz[:, i, a, b] += c[q] * v
                if a != b:
                    Fzz[:, i, b, a] += c[q] * v
        if py.N_FEATURES:
            Fz, Fzz = self._chain_rule_numpy(u, Fz, Fzz)
        return F, Fz, Fzz

    def _chain_rule_numpy(self, u, Gz, Gzz):
        """From ξ = [x, v, τ] to z = [x, u, τ]: F_z = G_z·P and F_zz = PᵀG_zzP + Σ_k G_{z,v_k}·E_k,
        with P = ∂ξ/∂z (identity except the block ∂v/∂u) and E_k = ∂²v_k/∂z² (only its u block)."""
        py = self._code.py
        K, n, m, mv = u.shape[0], self.n, self.m, py.N_FEATURES
        values = py.feature_derivatives(*[u[:, j] for j in range(m)])
        P = np.zeros((K, n + mv + 1, self.nz))
        P[:, np.arange(n), np.arange(n)] = 1.0
        P[:, -1, -1] = 1.0
        E = np.zeros((K, mv, self.nz, self.nz))
        for (k, j), v in zip(py.FEATURE_JAC, values):
            P[:, n + k, n + j] = v
        for (k, j, l_), v in zip(py.FEATURE_HESS, values[len(py.FEATURE_JAC):]):
            E[:, k, n + j, n + l_] = v
            E[:, k, n + l_, n + j] = v
        Fz = Gz @ P
        Pt = np.swapaxes(P, -1, -2)[:, None]
        Fzz = Pt @ Gzz @ P[:, None] + np.einsum("kiv,kvcd->kicd", Gz[:, :, n:n + mv], E)
        return Fz, 0.5 * (Fzz + np.swapaxes(Fzz, -1, -2))  # exactly symmetric, like the C kernel
