"""Validation of (x, u, τ) inputs shared by every flow: shapes, finiteness, τ ≥ 0."""
from __future__ import annotations

import numpy as np


def _finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise ValueError(f"{name} must be finite, got {bad} in {name}={np.array2string(arr, threshold=20)}")


def as_batch(x, u, tau, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Check and convert to float64 arrays x (K, n), u (K, m), τ (K,); the flag says if a batch was given.

    A single point is x (n,), u (m,), τ scalar. Raises ValueError naming the argument and value.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64)
    batched = x.ndim == 2
    if x.ndim not in (1, 2) or x.shape[-1] != n:
        raise ValueError(f"x must have shape ({n},) or (K, {n}), got {x.shape}")
    K = x.shape[0] if batched else 1
    want_u = (K, m) if batched else (m,)
    if u.shape != want_u:
        raise ValueError(f"u must have shape {want_u} to match x of shape {x.shape}, got {u.shape}")
    want_tau = (K,) if batched else ()
    if tau.shape != want_tau:
        raise ValueError(f"tau must have shape {want_tau} to match x of shape {x.shape}, got {tau.shape}")
    _finite("x", x)
    _finite("u", u)
    _finite("tau", tau)
    if np.any(tau < 0):
        raise ValueError(f"tau must be >= 0, got {tau[tau < 0].ravel()[0]}")
    return x.reshape(K, n), u.reshape(K, m), tau.reshape(K), batched


def as_sequence(x0, U, T, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check a rollout's start x0 (n,), controls U (N, m) and steps T (N,)."""
    x0 = np.asarray(x0, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if x0.shape != (n,):
        raise ValueError(f"x0 must have shape ({n},), got {x0.shape}")
    if U.ndim != 2 or U.shape[1] != m:
        raise ValueError(f"U must have shape (N, {m}), got {U.shape}")
    if T.shape != (U.shape[0],):
        raise ValueError(f"T must have shape ({U.shape[0]},) to match U, got {T.shape}")
    _finite("x0", x0)
    _finite("U", U)
    _finite("T", T)
    if np.any(T < 0):
        raise ValueError(f"T must be >= 0, got {T[T < 0][0]}")
    return x0, np.ascontiguousarray(U), np.ascontiguousarray(T)
