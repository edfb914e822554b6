"""The BO-DDP problem: a Task (eq. 9), the TaylorFlow it is planned over, and costs with derivatives.

Costs are written against z = [x, u, τ]: `stage_derivatives` returns l_z (N, nz) and l_zz (N, nz, nz),
`terminal_derivatives` V_x and V_xx at x_N. The eq. (9) values themselves come from the Task, the same
functions the environment's reward uses.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from bo_ddp_gym import TaylorFlow
from bo_ddp_gym.tasks import Task, car_task, cartpole_task, quadcopter_task


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """A Task with its flow. `warm_start` selects the cost of eq. (10) with τ fixed (Algorithm 1, step 1);
    `barrier` > 0 adds the log-barrier −barrier·Σ log(slack / width) of the box u_lower < u < u_upper,
    0 < τ < τ_max (the solver's interior-point stages; the slack is normalized by the box width so one
    barrier weight suits every model's units)."""

    task: Task
    flow: TaylorFlow
    warm_start: bool = False
    w_e1: float = 1.0
    w_f1: float = 5000.0
    barrier: float = 0.0

    @classmethod
    def from_task(cls, task: Task, order: int = 4, backend: str = "auto") -> "Problem":
        return cls(task=task, flow=TaylorFlow(task.model, order=order, backend=backend))

    @property
    def n(self) -> int:
        return self.task.n

    @property
    def m(self) -> int:
        return self.task.m

    @property
    def nz(self) -> int:
        return self.task.n + self.task.m + 1

    def for_warm_start(self, w_e1: float, w_f1: float) -> "Problem":
        return dataclasses.replace(self, warm_start=True, w_e1=float(w_e1), w_f1=float(w_f1))

    def with_barrier(self, barrier: float) -> "Problem":
        return dataclasses.replace(self, barrier=float(barrier))

    def _slacks(self, U: np.ndarray, T: np.ndarray) -> tuple:
        """The four sides of the box: u − u_lower, u_upper − u, τ, τ_max − τ."""
        t = self.task
        return U - t.u_lower, t.u_upper - U, T, t.tau_max - T

    def barrier_cost(self, U: np.ndarray, T: np.ndarray) -> float:
        """−barrier·Σ log(slack / width); +inf outside the open box, 0 when barrier = 0."""
        if self.barrier == 0.0:
            return 0.0
        t = self.task
        width_u = t.u_upper - t.u_lower
        sides = zip(self._slacks(U, T), (width_u, width_u, t.tau_max, t.tau_max))
        total = 0.0
        for s, w in sides:
            if np.any(s <= 0):
                return math.inf
            total += float(np.sum(np.log(s / w)))
        return -self.barrier * total

    # --- costs ---------------------------------------------------------------------------
    def cost(self, X: np.ndarray, U: np.ndarray, T: np.ndarray) -> float:
        """The objective being minimized: eq. (9), or eq. (10) for a warm-start problem."""
        t = self.task
        if not self.warm_start:
            return t.total_cost(X, U, T) + self.barrier_cost(U, T)
        d = U - t.u_ref
        e = X[-1] - t.x_target
        return float(self.w_e1 * np.sum(d * d) + self.w_f1 * e @ e)

    def stage_derivatives(self, U: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """l_z (N, nz) and l_zz (N, nz, nz) of the stage cost; l does not depend on x."""
        t, n, m = self.task, self.n, self.m
        N = U.shape[0]
        d = U - t.u_ref
        lz = np.zeros((N, self.nz))
        lzz = np.zeros((N, self.nz, self.nz))
        iu = np.arange(n, n + m)
        if self.warm_start:  # eq. (10): w_e1·(u − u_ref)ᵀ(u − u_ref)
            lz[:, n:n + m] = 2 * self.w_e1 * d
            lzz[:, iu, iu] = 2 * self.w_e1
            return lz, lzz
        # eq. (9): w_e·(u − u_ref)ᵀ(u − u_ref)·τ + w_t·τ
        lz[:, n:n + m] = 2 * t.w_e * d * T[:, None]
        lz[:, -1] = t.w_e * np.sum(d * d, axis=1) + t.w_t
        lzz[:, iu, iu] = 2 * t.w_e * T[:, None]
        lzz[:, n:n + m, -1] = lzz[:, -1, n:n + m] = 2 * t.w_e * d
        if self.barrier > 0.0:
            a, b, c, e = self._slacks(U, T)
            mu = self.barrier
            lz[:, n:n + m] += mu * (1.0 / b - 1.0 / a)
            lz[:, -1] += mu * (1.0 / e - 1.0 / c)
            lzz[:, iu, iu] += mu * (1.0 / a**2 + 1.0 / b**2)
            lzz[:, -1, -1] += mu * (1.0 / c**2 + 1.0 / e**2)
        return lz, lzz

    def terminal_derivatives(self, x_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = self.w_f1 if self.warm_start else self.task.w_f
        return 2 * w * (x_N - self.task.x_target), 2 * w * np.eye(self.n)


def car_problem(w_t_over_w_e: float = 1.0, order: int = 4, **overrides) -> Problem:
    """The paper's car problem (Sec. V-A); keywords override Task fields."""
    return Problem.from_task(car_task(w_t_over_w_e, **overrides), order=order)


def quadcopter_problem(w_t_over_w_e: float = 199.0, order: int = 4, **overrides) -> Problem:
    """The paper's quadcopter problem (Sec. V-B); keywords override Task fields."""
    return Problem.from_task(quadcopter_task(w_t_over_w_e, **overrides), order=order)


def cartpole_problem(w_t_over_w_e: float = 1.0, order: int = 4, **overrides) -> Problem:
    """Cart-pole swing-up; keywords override Task fields."""
    return Problem.from_task(cartpole_task(w_t_over_w_e, **overrides), order=order)


PROBLEMS = {"car": car_problem, "quadcopter": quadcopter_problem, "cartpole": cartpole_problem}
