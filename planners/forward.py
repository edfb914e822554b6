"""The DDP forward pass: apply û = ū + α·k + K·(x − x̄), clamp to the box and τ bounds, rule (11), roll out."""
from __future__ import annotations

import numpy as np


def forward_pass(flow, x0: np.ndarray, X: np.ndarray, U: np.ndarray, T: np.ndarray, k: np.ndarray, K: np.ndarray,
                 alpha: float, u_lower: np.ndarray, u_upper: np.ndarray, tau_lower: np.ndarray,
                 tau_upper: np.ndarray, tau_min: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """New (X, U, T); τ bounds are per step (trust region ∩ [0, τ_max]); τ ≤ τ_min becomes 0 (rule 11)."""
    N, m = U.shape
    Xn = np.empty_like(X)
    Un = np.empty_like(U)
    Tn = np.empty_like(T)
    Xn[0] = x0
    for t in range(N):
        du = alpha * k[t] + K[t] @ (Xn[t] - X[t])
        Un[t] = np.minimum(np.maximum(U[t] + du[:m], u_lower), u_upper)
        tau = min(max(T[t] + du[m], tau_lower[t]), tau_upper[t])
        Tn[t] = 0.0 if tau <= tau_min else tau
        Xn[t + 1] = flow._step_checked(Xn[t : t + 1], Un[t : t + 1], Tn[t : t + 1])[0]
    return Xn, Un, Tn
