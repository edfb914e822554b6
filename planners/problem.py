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
    # The augmented Lagrangian of the task's obstacles (planners.constrained): multipliers λ (N, K) of the
    # constraints c = r² − ‖p − center‖² ≤ 0 at the step states x_1 … x_N, and the penalty ρ > 0; the cost gains
    # Σ (max(0, λ + ρc)² − λ²)/(2ρ) (Powell-Hestenes-Rockafellar). ρ = 0: the obstacles are not in the cost
    multipliers: np.ndarray | None = None
    penalty: float = 0.0
    # The alternative to the augmented Lagrangian (planners.constrained.solve_state_barrier): a log-barrier
    # −state_barrier·Σ log g(x_k) on the obstacles' clearances g > 0 at the step states (+inf where a step
    # state is inside one); 0: none
    state_barrier: float = 0.0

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

    @property
    def constrained(self) -> bool:
        """Whether the cost carries the obstacles' terms (augmented Lagrangian or state log-barrier)."""
        return (self.penalty > 0 or self.state_barrier > 0) and bool(self.task.obstacles)

    def with_state_barrier(self, weight: float) -> "Problem":
        if not (math.isfinite(weight) and weight > 0):
            raise ValueError(f"the state barrier weight must be finite and > 0, got {weight!r}")
        N, K = self.task.horizon, len(self.task.obstacles)
        return dataclasses.replace(self, state_barrier=float(weight), multipliers=np.zeros((N, K)), penalty=0.0)

    def with_multipliers(self, multipliers: np.ndarray, penalty: float) -> "Problem":
        K = len(self.task.obstacles)
        lam = np.array(multipliers, dtype=np.float64)
        if lam.shape != (self.task.horizon, K) or np.any(lam < 0) or not np.all(np.isfinite(lam)):
            raise ValueError(f"multipliers must be finite, >= 0 and of shape ({self.task.horizon}, {K}), got {lam.shape}")
        if not (math.isfinite(penalty) and penalty > 0):
            raise ValueError(f"penalty must be finite and > 0, got {penalty!r}")
        return dataclasses.replace(self, multipliers=lam, penalty=float(penalty))

    def constraint_values(self, X: np.ndarray) -> np.ndarray:
        """c = r² − ‖p − center‖² (N, K) at the step states x_1 … x_N: ≤ 0 outside every obstacle."""
        return -self.task.clearances(np.asarray(X)[1:])

    def constraint_cost(self, X: np.ndarray) -> float:
        """Σ (max(0, λ + ρc)² − λ²)/(2ρ) over the step states and obstacles; 0 when not constrained."""
        if not self.constrained:
            return 0.0
        if self.state_barrier > 0:
            g = self.task.clearances(np.asarray(X)[1:])
            if not np.all(g > 0):   # a step state inside an obstacle (or NaN): outside the barrier's domain
                return math.inf
            return -self.state_barrier * float(np.sum(np.log(g)))
        lam, rho = self.multipliers, self.penalty
        with np.errstate(over="ignore", invalid="ignore"):   # a line-search trial that flew off: +inf, rejected
            value = float(np.sum(np.maximum(0.0, lam + rho * self.constraint_values(X)) ** 2 - lam ** 2) / (2 * rho))
        return value if math.isfinite(value) else math.inf

    def _constraint_derivatives(self, X_steps: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient (M, n) and Gauss-Newton Hessian (M, n, n) of the constraint terms at states X_steps (M, n)
        with multipliers lam (M, K): w·∇c and ρ·∇c∇cᵀ where w = max(0, λ + ρc) > 0. A ball's own curvature
        w·∇²c = −2w·I is left out, as ALTRO does, so the term never makes Q_zz indefinite; a general state
        constraint adds the positive semidefinite part of w·∇²c (its eigenvalues clipped at 0): measured on
        the car with the parabola x ≥ 0.15y² − 0.05, which binds along an arc, Gauss-Newton alone left every
        inner solve at its iteration limit (29,523 iterations in 20 rounds, 34 s, not converged), with it
        347 iterations in 6 rounds, converged at IPOPT's optimum."""
        if self.state_barrier > 0:
            return self._state_barrier_derivatives(X_steps)
        M, n = X_steps.shape
        gx, gxx = np.zeros((M, n)), np.zeros((M, n, n))
        rho = self.penalty
        for j, ob in enumerate(self.task.obstacles):   # c = −clearance: a ball's r² − ‖p − center‖², or −g(x)
            clearance, gradient = ob.clearance_and_gradient(X_steps)
            w = np.maximum(0.0, lam[:, j] - rho * clearance)
            gx -= w[:, None] * gradient
            on = (w > 0).astype(np.float64)
            gxx += (rho * on)[:, None, None] * np.einsum("ki,kj->kij", gradient, gradient)
            active = np.flatnonzero(w > 0)
            if active.size:
                gxx[active] += ob.convex_curvature(X_steps[active], w[active])
        return gx, gxx

    def _state_barrier_derivatives(self, X_steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient −μ∇g/g and Hessian μ∇g∇gᵀ/g² plus the positive semidefinite part of −μ∇²g/g of the state
        log-barrier (a ball's −2μI/g is left out, as in the augmented Lagrangian's Gauss-Newton form)."""
        M, n = X_steps.shape
        gx, gxx = np.zeros((M, n)), np.zeros((M, n, n))
        mu = self.state_barrier
        for ob in self.task.obstacles:   # −μ log g: ∇ = −μ∇g/g, ∇² = μ∇g∇gᵀ/g² + (μ/g)·∇²c with c = −g
            g, grad = ob.clearance_and_gradient(X_steps)
            g = np.maximum(g, 1e-300)
            gx -= (mu / g)[:, None] * grad
            gxx += (mu / g ** 2)[:, None, None] * np.einsum("ki,kj->kij", grad, grad)
            gxx += ob.convex_curvature(X_steps, mu / g)
        return gx, gxx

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
            return t.total_cost(X, U, T) + self.barrier_cost(U, T) + self.constraint_cost(X)
        d = U - t.u_ref
        e = X[-1] - t.x_target
        return float(self.w_e1 * np.sum(d * d) + self.w_f1 * e @ e)

    def stage_derivatives(self, U: np.ndarray, T: np.ndarray, X: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """l_z (N, nz) and l_zz (N, nz, nz) of the stage cost. Eq. (9)'s l does not depend on x; the obstacles'
        augmented Lagrangian terms (when `constrained`) do, at the states x_1 … x_{N−1} of X (N+1, n)."""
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
        if self.constrained and N > 1:
            if X is None:
                raise ValueError("stage_derivatives of a problem with obstacles needs the states X")
            gx, gxx = self._constraint_derivatives(np.asarray(X)[1:N], self.multipliers[:N - 1])
            lz[1:, :n] += gx
            lzz[1:, :n, :n] += gxx
        return lz, lzz

    def terminal_derivatives(self, x_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """V_x and V_xx at x_N: the terminal cost's, plus the obstacles' terms at x_N when constrained."""
        w = self.w_f1 if self.warm_start else self.task.w_f
        Vx, Vxx = 2 * w * (x_N - self.task.x_target), 2 * w * np.eye(self.n)
        if self.constrained and not self.warm_start:
            gx, gxx = self._constraint_derivatives(np.asarray(x_N)[None], self.multipliers[-1:])
            Vx, Vxx = Vx + gx[0], Vxx + gxx[0]
        return Vx, Vxx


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
