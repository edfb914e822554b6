"""The planning task of the paper's eq. (9), shared by the environments and the planner.

A `Task` holds a model, the horizon N, start and target, the weights (w_e, w_t, w_f), the control and τ
bounds, the rule-(11) threshold τ_min and the planner's per-iteration τ trust region. Its cost
functions are the only implementation of eq. (9) in the project: the env's reward is their negative
and the planner minimizes them, so a plan's cost and its replayed return agree to round-off.
Paper defaults are one call away: `car_task(w_t_over_w_e=1.0)`, `quadcopter_task(...)`, `cartpole_task(...)`.
"""
from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from bo_ddp_gym.models import Car, CartPole, DynamicsModel, Quadcopter


def _vector(name: str, value, size: int) -> np.ndarray:
    arr = np.array(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    arr.setflags(write=False)
    return arr


def _scalar(name: str, value, minimum: float = 0.0, strict: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < minimum or (strict and v == minimum):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be finite and {rel} {minimum}, got {value!r}")
    return v


POSITION_NAMES = ("x", "y", "z")
# Default layouts (BODDP-CarObstacles-v0, BODDP-QuadcopterObstacles-v0, benchmarks/obstacles.py): on the
# unconstrained optimal paths at the default ratios — the car's at w_t/w_e = 1 (its states 33 and 66), the
# quadcopter's at 199 (its state 50) — so that they block the unconstrained optimum
CAR_OBSTACLES = ((0.126, 1.307, 0.2), (1.208, 2.842, 0.2))
QUADCOPTER_OBSTACLES = ((0.318, 0.954, 1.522, 0.3),)


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """A ball the step states must stay out of: ‖x[indices] − center‖ ≥ radius (a circle in the car's x-y plane,
    a sphere in the quadcopter's position space). `Obstacle.from_spec(model, (cx, cy, r))` reads the
    position coordinates by name: the model's states named x, y (and z for a 4-number spec)."""

    center: tuple
    radius: float
    indices: tuple

    def __post_init__(self) -> None:
        center = tuple(float(c) for c in np.atleast_1d(self.center))
        indices = tuple(int(i) for i in np.atleast_1d(self.indices))
        if len(center) != len(indices) or not center:
            raise ValueError(f"an obstacle's center {center} and state indices {indices} must have the same length")
        if not all(math.isfinite(c) for c in center):
            raise ValueError(f"an obstacle's center must be finite, got {center}")
        radius = float(self.radius)
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"an obstacle's radius must be finite and > 0, got {self.radius!r}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "radius", radius)

    @classmethod
    def from_spec(cls, model: DynamicsModel, spec) -> "Obstacle":
        """(cx, cy, r) or (cx, cy, cz, r) over the model's states named x, y, z."""
        values = [float(v) for v in spec]
        d = len(values) - 1
        names = POSITION_NAMES[:d]
        if not 1 <= d <= 3 or any(nm not in model.state_names for nm in names):
            raise ValueError(f"an obstacle of {model.name} is (cx, cy, r) or (cx, cy, cz, r) over its states named "
                             f"{POSITION_NAMES[:max(d, 2)]}; its states are {model.state_names}, got {tuple(spec)}")
        return cls(tuple(values[:d]), values[d], tuple(model.state_names.index(nm) for nm in names))

    def clearance(self, X) -> np.ndarray:
        """‖x[indices] − center‖² − radius² per state (…, n) → (…): ≥ 0 outside the obstacle."""
        d = np.asarray(X, dtype=np.float64)[..., list(self.indices)] - np.asarray(self.center)
        return np.einsum("...i,...i->...", d, d) - self.radius ** 2

    def gradient(self, X) -> np.ndarray:
        """∇ of the clearance per state: (…, n) → (…, n), 2·(p − center) in the position states."""
        X = np.asarray(X, dtype=np.float64)
        out = np.zeros(X.shape)
        out[..., list(self.indices)] = 2.0 * (X[..., list(self.indices)] - np.asarray(self.center))
        return out

    def clearance_and_gradient(self, X) -> tuple[np.ndarray, np.ndarray]:
        """(clearance (…), its gradient (…, n)) per state (…, n)."""
        return self.clearance(X), self.gradient(X)

    def convex_curvature(self, X, weights) -> np.ndarray:
        """The positive semidefinite part of weights·∇²c, c = −clearance, per state: (M, n, n). A ball's
        ∇²c = −2I is negative definite, so this is 0 (what ALTRO's Gauss-Newton form leaves out)."""
        X = np.asarray(X, dtype=np.float64)
        return np.zeros(X.shape[:-1] + (X.shape[-1], X.shape[-1]))

    def symbolic(self, x: list, module=None) -> object:
        """The clearance of the states x (a list of n expressions, e.g. casadi's for the NLP reference)."""
        return sum((x[i] - c) ** 2 for i, c in zip(self.indices, self.center)) - self.radius ** 2


@dataclasses.dataclass(frozen=True)
class StateConstraint:
    """A smooth constraint g(x) ≥ 0 at every step state, g a sympy expression of the model's states (by
    name): `StateConstraint.of(model, "y - 0.3*x**2 + 0.1")` or a sympy expression of `model.x_sym`.
    Tasks take it among their obstacles; the planner, the NLP reference and the envs treat it as they
    treat a ball (`clearance` is g itself, ≥ 0 where allowed). Equal when the expressions are."""

    expression: object   # a sympy expression
    state_names: tuple

    def __post_init__(self) -> None:
        import sympy

        from bo_ddp_gym.integrators.codegen import straight_line
        from bo_ddp_gym.integrators.symbolic import _renamed

        expr = self.expression
        names = tuple(self.state_names)
        symbols = [sympy.Symbol(nm, real=True) for nm in names]
        if isinstance(expr, str):
            try:
                expr = sympy.sympify(expr, locals={nm: sym for nm, sym in zip(names, symbols)})
            except (sympy.SympifyError, SyntaxError, TypeError) as err:
                raise ValueError(f"a state constraint must be a sympy expression of the states {names}, got "
                                 f"{self.expression!r} ({err})") from None
        if not isinstance(expr, sympy.Expr):
            raise TypeError(f"a state constraint must be a sympy expression or a string, got {type(expr).__name__}")
        by_name = {str(sym): sym for sym in symbols}
        expr = expr.subs({sym: by_name[str(sym)] for sym in expr.free_symbols if str(sym) in by_name})
        unknown = sorted(str(sym) for sym in expr.free_symbols if str(sym) not in by_name)
        if unknown:
            raise ValueError(f"state constraint {expr}: symbols {unknown} are not states of the model {names}")
        object.__setattr__(self, "expression", expr)
        object.__setattr__(self, "state_names", names)
        gradient = [sympy.diff(expr, sym) for sym in symbols]
        hessian = [sympy.diff(d, sym) for d in gradient for sym in symbols]
        xi = [f"xi_{i}" for i in range(len(names))]   # canonical names, as the generated vector field's
        exprs = _renamed(sympy.Matrix([expr] + gradient + hessian), tuple(symbols), xi)
        stmts, outs = straight_line(exprs, _symengine_symbols(xi), "py")
        src = f"def g({', '.join(xi)}):\n" + "".join(f"    {st}\n" for st in stmts) + \
            "    return [" + ", ".join(outs) + "]\n"
        object.__setattr__(self, "_source", src)
        namespace: dict = {"np": np}
        exec(compile(src, f"<state constraint {expr}>", "exec"), namespace)
        object.__setattr__(self, "_g", namespace["g"])

    @classmethod
    def of(cls, model: DynamicsModel, expression) -> "StateConstraint":
        return cls(expression, tuple(model.state_names))

    def _values(self, X) -> list:
        X = np.asarray(X, dtype=np.float64)
        out = self._g(*[X[..., i] for i in range(X.shape[-1])])
        return [np.broadcast_to(np.asarray(v, dtype=np.float64), X.shape[:-1]) for v in out]

    def clearance(self, X) -> np.ndarray:
        """g per state: (…, n) → (…), ≥ 0 where allowed."""
        value = self._values(X)[0]
        return np.array(value, dtype=np.float64)

    def gradient(self, X) -> np.ndarray:
        """∇g per state: (…, n) → (…, n)."""
        n = len(self.state_names)
        return np.stack(self._values(X)[1:n + 1], axis=-1)

    def hessian(self, X) -> np.ndarray:
        """∇²g per state: (…, n) → (…, n, n)."""
        n = len(self.state_names)
        H = np.stack(self._values(X)[n + 1:], axis=-1)
        return H.reshape(H.shape[:-1] + (n, n))

    def clearance_and_gradient(self, X) -> tuple[np.ndarray, np.ndarray]:
        """(g (…), ∇g (…, n)) per state (…, n), from one evaluation of the generated code."""
        values, n = self._values(X), len(self.state_names)
        return np.array(values[0]), np.stack(values[1:n + 1], axis=-1)

    def convex_curvature(self, X, weights) -> np.ndarray:
        """The positive semidefinite part of weights·∇²c, c = −g, per state (eigenvalues clipped at 0):
        X (M, n), weights (M,) ≥ 0 → (M, n, n)."""
        vals, vecs = np.linalg.eigh(-np.asarray(weights)[:, None, None] * self.hessian(X))
        return np.einsum("kij,kj,klj->kil", vecs, np.maximum(vals, 0.0), vecs)

    def symbolic(self, x: list, module) -> object:
        """g of the states x (a list of n expressions of `module`: casadi for the NLP reference)."""
        namespace: dict = {"np": module}
        exec(self._source, namespace)
        return namespace["g"](*x)[0]

    def __getstate__(self) -> dict:
        return {"expression": self.expression, "state_names": self.state_names}

    def __setstate__(self, state: dict) -> None:
        object.__setattr__(self, "expression", state["expression"])
        object.__setattr__(self, "state_names", state["state_names"])
        self.__post_init__()

    def __str__(self) -> str:
        return f"{self.expression} >= 0"


def _symengine_symbols(names: list) -> list:
    import symengine

    return [symengine.Symbol(nm) for nm in names]


def _constraint(model: DynamicsModel, spec):
    """A task constraint from what a user passes: an Obstacle or a StateConstraint, a (cx, cy[, cz], r)
    spec, or a g(x) ≥ 0 as a sympy expression or string."""
    import sympy

    if isinstance(spec, (Obstacle, StateConstraint)):
        return spec
    if isinstance(spec, (str, sympy.Expr)):
        return StateConstraint.of(model, spec)
    return Obstacle.from_spec(model, spec)


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """Eq. (9): minimize Σ_k w_e·(u_k−u_ref)ᵀ(u_k−u_ref)·τ_k + w_t·τ_k + w_f·‖x_N − x_target‖².

    u_lower ≤ u ≤ u_upper, 0 ≤ τ ≤ tau_max; τ ≤ tau_min is set to 0 (rule 11); tau_trust is the
    planner's δτ (±, per iteration); tau_init the initial uniform step; start_spread the half-widths of
    the uniform box around x_start that environments draw from with `randomize_start`.
    """

    model: DynamicsModel
    horizon: int
    x_start: np.ndarray
    x_target: np.ndarray
    w_e: float
    w_t: float
    w_f: float
    u_lower: np.ndarray
    u_upper: np.ndarray
    tau_max: float
    tau_min: float
    tau_trust: float
    tau_init: float
    u_ref: np.ndarray
    start_spread: np.ndarray
    obstacles: tuple = ()   # Obstacle (or (cx, cy, r) / (cx, cy, cz, r) specs) and StateConstraint (or g(x) ≥ 0
    # as a sympy expression / string of the states): every step state x_1 … x_N outside / satisfies them

    def __post_init__(self) -> None:
        n, m = self.model.n, self.model.m
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, (int, np.integer)) or self.horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {self.horizon!r}")
        set_ = object.__setattr__
        set_(self, "horizon", int(self.horizon))
        for name, size in [("x_start", n), ("x_target", n), ("u_lower", m), ("u_upper", m), ("u_ref", m),
                           ("start_spread", n)]:
            set_(self, name, _vector(name, getattr(self, name), size))
        for name in ("w_e", "w_t", "w_f"):
            set_(self, name, _scalar(name, getattr(self, name)))
        set_(self, "tau_max", _scalar("tau_max", self.tau_max, strict=True))
        set_(self, "tau_min", _scalar("tau_min", self.tau_min))
        set_(self, "tau_trust", _scalar("tau_trust", self.tau_trust, strict=True))
        set_(self, "tau_init", _scalar("tau_init", self.tau_init))
        bad = np.nonzero(self.u_lower > self.u_upper)[0]
        if bad.size:
            i = bad[0]
            raise ValueError(f"infeasible control bounds: u_lower[{i}] = {self.u_lower[i]} > u_upper[{i}] = {self.u_upper[i]}")
        if self.tau_min >= self.tau_max:
            raise ValueError(f"tau_min must be < tau_max, got tau_min={self.tau_min}, tau_max={self.tau_max}")
        if self.tau_init > self.tau_max:
            raise ValueError(f"tau_init must be <= tau_max={self.tau_max}, got {self.tau_init}")
        if np.any(self.start_spread < 0):
            raise ValueError(f"start_spread must be >= 0, got {self.start_spread}")
        obstacles = tuple(_constraint(self.model, o) for o in self.obstacles)
        for o in obstacles:
            if isinstance(o, Obstacle) and (max(o.indices) >= n or min(o.indices) < 0):
                raise ValueError(f"obstacle {o} indexes states outside 0 … {n - 1}")
            if isinstance(o, StateConstraint) and o.state_names != tuple(self.model.state_names):
                raise ValueError(f"state constraint {o} is over the states {o.state_names}, the model's are "
                                 f"{self.model.state_names}")
        set_(self, "obstacles", obstacles)

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def m(self) -> int:
        return self.model.m

    def replace(self, **changes) -> "Task":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def remaining(self, steps: int, x_start, x_target=None, obstacles=None) -> "Task":
        """The task of a re-plan: `steps` steps from x_start (n,) to x_target (default this task's), among
        `obstacles` (default this task's; an episode's own with randomized layouts), every other field this
        task's. What replace(horizon=…, x_start=…, x_target=…) returns, with only the changed fields validated
        (an MPC re-plan at every step paid ~45 µs for re-checking the unchanged ones)."""
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {steps!r}")
        task = copy.copy(self)
        set_ = object.__setattr__
        set_(task, "horizon", int(steps))
        set_(task, "x_start", _vector("x_start", x_start, self.n))
        if x_target is not None:
            set_(task, "x_target", _vector("x_target", x_target, self.n))
        if obstacles is not None and tuple(obstacles) != self.obstacles:
            if not all(isinstance(o, StateConstraint) or (isinstance(o, Obstacle) and max(o.indices) < self.n)
                       for o in obstacles):
                raise ValueError(f"obstacles must be Obstacle objects over this task's {self.n} states, got {obstacles}")
            set_(task, "obstacles", tuple(obstacles))
        return task

    # --- eq. (9) -------------------------------------------------------------------------
    def energy(self, u, tau) -> np.ndarray:
        """(u − u_ref)ᵀ(u − u_ref)·τ per step; u (..., m), τ (...)."""
        d = np.asarray(u, dtype=np.float64) - self.u_ref
        return np.einsum("...i,...i->...", d, d) * np.asarray(tau, dtype=np.float64)

    def stage_cost(self, u, tau) -> np.ndarray:
        """w_e·(u − u_ref)ᵀ(u − u_ref)·τ + w_t·τ per step; u (..., m), τ (...)."""
        return self.w_e * self.energy(u, tau) + self.w_t * np.asarray(tau, dtype=np.float64)

    def terminal_cost(self, x) -> np.ndarray:
        """w_f·‖x − x_target‖²; x (..., n)."""
        d = np.asarray(x, dtype=np.float64) - self.x_target
        return self.w_f * np.einsum("...i,...i->...", d, d)

    def total_cost(self, X, U, T) -> float:
        """J of eq. (9) for states X (N+1, n), controls U (N, m), steps T (N,)."""
        return float(np.sum(self.stage_cost(U, T)) + self.terminal_cost(X[-1]))

    def clearances(self, X) -> np.ndarray:
        """Obstacle.clearance of every obstacle: (…, n) states → (…, K), ≥ 0 outside all of them."""
        X = np.asarray(X, dtype=np.float64)
        if not self.obstacles:
            return np.zeros(X.shape[:-1] + (0,))
        return np.stack([o.clearance(X) for o in self.obstacles], axis=-1)

    def apply_tau_rule(self, tau) -> np.ndarray:
        """Rule (11): τ_k = 0 where τ_k ≤ τ_min."""
        tau = np.asarray(tau, dtype=np.float64)
        return np.where(tau <= self.tau_min, 0.0, tau)


def _weights(w_t_over_w_e: float) -> tuple[float, float]:
    """(w_e, w_t) for a ratio: w_e = 1, w_t = ratio; ratio = ∞ means w_e = 0, w_t = 1 (paper's ∞ column)."""
    r = float(w_t_over_w_e)
    if math.isnan(r) or r < 0:
        raise ValueError(f"w_t_over_w_e must be >= 0 (inf allowed), got {w_t_over_w_e!r}")
    return (0.0, 1.0) if math.isinf(r) else (1.0, r)


def _task(model: DynamicsModel, w_t_over_w_e: float | None, overrides: dict, trust_divisor: float,
          **defaults) -> Task:
    """A Task with the model's start, target, bounds and u_ref, the shared defaults (N = 100, τ ≤ 100 ms,
    τ_min = 0.1 ms, τ₀ = τ_max/2, trust region δτ = τ_max/trust_divisor), the given system defaults,
    then the user's overrides (w_e and w_t instead of the ratio, or any Task field)."""
    if not isinstance(model, DynamicsModel):
        raise TypeError(f"model must be a bo_ddp_gym.DynamicsModel, got {type(model).__name__}")
    weights = {k: overrides.pop(k) for k in ("w_e", "w_t") if overrides.get(k) is not None}
    if weights and w_t_over_w_e is not None:
        raise ValueError("give either w_t_over_w_e or (w_e, w_t), not both")
    w_e, w_t = _weights(1.0 if w_t_over_w_e is None else w_t_over_w_e)
    weights = {"w_e": w_e, "w_t": w_t} | weights
    tau_max = float(overrides.get("tau_max", defaults.get("tau_max", 0.1)))
    fields = dict(model=model, horizon=100, x_start=model.x_start, x_target=model.x_target, **weights,
                  u_lower=model.u_lower, u_upper=model.u_upper, tau_max=tau_max, tau_min=1e-4,
                  tau_init=0.5 * tau_max, tau_trust=tau_max / trust_divisor, u_ref=model.u_ref,
                  start_spread=np.zeros(model.n))
    fields.update(defaults)
    fields.update(overrides)
    unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(Task)})
    if unknown:
        raise TypeError(f"unknown Task field(s) {unknown}; known: {[f.name for f in dataclasses.fields(Task)]}")
    return Task(**fields)


def make_task(model: DynamicsModel, w_t_over_w_e: float | None = None, **fields) -> Task:
    """The task of eq. (9) for any model, every field defaulted except the model:

    start and target from the model, w_t/w_e = 1 (or give `w_e` and `w_t`; ∞ means w_e = 0, w_t = 1),
    w_f = 5000, N = 100, τ_max = 0.1 s, τ_min = 1e-4 s, the paper's car's τ rules (initial step τ_max/2,
    trust region ±5 % of τ_max per iteration), u_ref from the model and start_spread = 0 (no randomized
    starts unless you give one: a fraction of your states' scale is a good choice). Any keyword overrides
    a Task field."""
    return _task(model, w_t_over_w_e, dict(fields), trust_divisor=20, w_f=5000.0)


def car_task(w_t_over_w_e: float = 1.0, **overrides) -> Task:
    """Sec. V-A: w_f = 5000, N = 100, τ ≤ 100 ms, δτ = ±5 ms (5 % of τ_max), τ₀ = 50 ms (τ_max/2), U₀ = 0."""
    model = overrides.pop("model", None) or Car()
    return _task(model, w_t_over_w_e, overrides, trust_divisor=20, w_f=5000.0,
                 start_spread=[0.5, 0.5, np.pi / 4, 0.0])


def quadcopter_task(w_t_over_w_e: float = 199.0, **overrides) -> Task:
    """Sec. V-B: as the car, but 600 ≤ u ≤ 650, δτ = ±2 ms (2 % of τ_max) and energy (u − u_hov)ᵀ(u − u_hov)·τ."""
    model = overrides.pop("model", None) or Quadcopter()
    return _task(model, w_t_over_w_e, overrides, trust_divisor=50, w_f=5000.0,
                 start_spread=[0.5, 0.5, 0.5] + [0.0] * 9)


def cartpole_task(w_t_over_w_e: float = 1.0, **overrides) -> Task:
    """Swing-up of the Fig. 2 cart-pole (not a task of the paper): |F| ≤ 10 N, N = 100, τ ≤ 100 ms."""
    model = overrides.pop("model", None) or CartPole()
    return _task(model, w_t_over_w_e, overrides, trust_divisor=20, w_f=1000.0, start_spread=[0.5, 0.3, 0.0, 0.0])


TASKS = {"car": car_task, "quadcopter": quadcopter_task, "cartpole": cartpole_task}
