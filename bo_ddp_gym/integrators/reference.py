"""Independent reference flows with the same `step`/`rollout` interface as TaylorFlow."""
from __future__ import annotations

import numpy as np

from bo_ddp_gym.integrators.build import vector_field_function
from bo_ddp_gym.integrators.inputs import as_batch, as_sequence
from bo_ddp_gym.models.base import DynamicsModel


class _FlowBase:
    def __init__(self, model: DynamicsModel) -> None:
        self.model = model
        self.n, self.m = model.n, model.m
        self.f = vector_field_function(model)

    def __reduce__(self):
        return (type(self), (self.model,))

    def step(self, x, u, tau) -> np.ndarray:
        """x_next after holding u for τ; x (n,) or (K, n), u (m,) or (K, m), τ scalar or (K,)."""
        x, u, tau, batched = as_batch(x, u, tau, self.n, self.m)
        out = self._step_checked(x, u, tau)
        return out if batched else out[0]

    def rollout(self, x0, U, T) -> np.ndarray:
        """States X (N+1, n) from x0 under U (N, m), T (N,)."""
        x0, U, T = as_sequence(x0, U, T, self.n, self.m)
        X = np.empty((U.shape[0] + 1, self.n))
        X[0] = x0
        for k in range(U.shape[0]):
            X[k + 1] = self._step_checked(X[k : k + 1], U[k : k + 1], T[k : k + 1])[0]
        return X


class RK4Flow(_FlowBase):
    """One classical Runge-Kutta 4 step of length τ (vectorized over a batch)."""

    def _step_checked(self, x, u, tau):
        h = tau[:, None]
        k1 = self.f(x, u)
        k2 = self.f(x + 0.5 * h * k1, u)
        k3 = self.f(x + 0.5 * h * k2, u)
        k4 = self.f(x + h * k3, u)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class ExactFlow(_FlowBase):
    """A high-accuracy ODE solve (DOP853) of one step: the 'real plant' for the environments."""

    def __init__(self, model: DynamicsModel, rtol: float = 1e-10, atol: float = 1e-12) -> None:
        super().__init__(model)
        self.rtol, self.atol = rtol, atol

    def __reduce__(self):
        return (type(self), (self.model, self.rtol, self.atol))

    def _step_checked(self, x, u, tau):
        from scipy.integrate import solve_ivp  # deferred: scipy.integrate costs 0.5 s to import

        out = x.copy()
        for k in range(x.shape[0]):
            if tau[k] == 0.0:
                continue
            uk = u[k]
            sol = solve_ivp(lambda t, s: self.f(s, uk), (0.0, tau[k]), x[k], method="DOP853",
                            rtol=self.rtol, atol=self.atol)
            out[k] = sol.y[:, -1]
        return out
