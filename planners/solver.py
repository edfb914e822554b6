"""BO-DDP (Algorithm 1): second-order box-constrained DDP over [u, τ], with the warm start of eq. (10).

    result = solve(car_problem(w_t_over_w_e=1.0))
    result.cost, result.U, result.T, result.X, result.K, result.converged, result.reason

Each iteration: derivatives of the Taylor flow along the nominal trajectory, a backward pass
(Levenberg-Marquardt μ on Q_ûû, raised and redone if a free block is not positive definite), a
line-search forward pass accepted on actual vs expected reduction, rule (11) applied to 𝒯.
At w_e = 0 (minimum time) these iterations are preceded by interior-point stages: the same iterations
on log-barrier problems of the [u, τ] box with decreasing weights (`SolverOptions.barrier`).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Callable

import numpy as np

from planners.backward import BackwardResult, backward_pass
from planners.forward import forward_pass
from planners.optimality import descent_probe, kkt_residual
from planners.problem import Problem


@dataclasses.dataclass
class SolverOptions:
    """Stopping, regularization and line-search settings (defaults after Tassa's iLQG)."""

    max_iter: int = 1000               # all iterations of a solve (stages, polish; each attempt of the fallback)
    second_order: bool = True          # False: iLQR / Gauss-Newton (drop V_x·F_zz)
    tol_grad: float = 1e-7             # mean over steps of max_i |k_i| / (|û_i| + 1)
    tol_fun: float = 1e-10             # relative cost improvement of an accepted step
    mu_init: float = 1.0               # Tassa's default; 1e-6 crawled at w_e = 0 (car ∞: 8e-4 vs 2e-5 gap at 1000 it)
    mu_min: float = 1e-8
    mu_max: float = 1e10
    mu_factor: float = 1.6
    mu_converge_max: float = 1e-2      # guard: never declare convergence with μ above this
    alphas: tuple = tuple(10.0 ** np.linspace(0, -3, 11))
    z_min: float = 0.0                 # accept if actual/expected reduction > z_min
    # Levenberg-Marquardt term μ·D added to Q_ûû. "normalized": D = diag((τ_max/(u_max − u_min))², 1), the
    # identity in the box-normalized controls δu/(u_max − u_min), δτ/τ_max, so a model's units do not set
    # the damping (the quadcopter's rotor speeds span 50 rad/s, the car's steering π rad/s); "fixed":
    # D = diag(reg_u, …, reg_u, 1); "scaled": D = reg_floor + |diag Q_ûû| (Marquardt's scaling)
    regularization: str = "normalized"
    reg_u: float = 1e-3
    reg_floor: float = 1e-2
    # Interior-point stages (log-barrier on the box of [u, τ], see Problem.barrier) before the box-QP
    # BO-DDP. "auto": first when w_e = 0, where the box-QP iterations stall (README, solver status);
    # otherwise only if the box-QP iterations end unconverged, from the same start, keeping the better plan
    # (max_iter then bounds each of the two attempts), and in a cold multi-start solve (tau_starts) also from
    # the best start when that one stopped on the stall test (SolveResult.stalled)
    barrier: str = "auto"              # "auto", "on" or "off"
    barrier_schedule: tuple = (3e-2, 3e-3, 3e-4, 3e-5, 3e-6)
    barrier_max_iter: int = 100        # per barrier stage
    barrier_polish_iter: int = 1000    # cap on the box-QP BO-DDP iterations after the last stage (rule 11 applied;
    #                                    within what the stages left of max_iter, so by default all of that: the
    #                                    stages take ≤ 500). It was 200: the quadcopter at w_t/w_e = ∞ with
    #                                    N = 800 / 1600 (benchmarks/horizon.py) needs ~300 / ~530 polish iterations
    #                                    and ended unconverged at the cap; at N = 100 the polish stalls well before
    # The polish after the stages stops converged when J improved by less than tol_stall (relative) over the last
    # stall_window iterations and no projected-gradient step lowers J by more than tol_probe
    # (planners.optimality.descent_probe): at w_e = 0 μ stays ~1e3, so the tests above (μ < mu_converge_max) never
    # pass, while J creeps by < 1e-7 per iteration near the optimum. Chosen on car N = 30, 100 and the quadcopter
    # (README): a window of 10 stopped N = 30 early (J 1e-5 above what 50 more iterations reach); the probe is
    # 4e-8 … 8e-7 at the stalled optima and 1.5e-5 at a quadcopter plan 8.5 % above the optimum (box-QP only)
    tol_stall: float = 2e-6
    stall_window: int = 30
    tol_probe: float = 5e-6
    # The same test on each start of a cold multi-start solve (T0 not given) uses a looser J tolerance: a start
    # only has to show which basin it is in and end near that basin's minimum — the best start, if it stalled, is
    # handed on to the interior-point stages (solve()), whose polish uses tol_stall. Measured on the 64 cases of
    # benchmarks/zoo.py (docs/generality.md): 1e-4 cuts the median iterations at finite ratios from 637.5 to
    # ~500 with the same 60 cases at the target and gaps to IPOPT ≤ 0.01 % wherever they were; 2e-6 (tol_stall)
    # leaves the starts crawling at ~1e-6 per iteration for hundreds of iterations (the cart-pole's starts are
    # within 1e-4 of their final J after ~200 iterations, within 1e-6 after ~350-600)
    tol_stall_start: float = 1e-4
    reseed_zero_steps: bool = True     # set u of τ = 0 steps to the minimizer of the Hamiltonian (J unchanged)
    # Cold starts (T0 not given): the solve is repeated from uniform initial steps τ₀ = f·τ_max for each f here
    # besides the task's tau_init, and the best plan is kept (the lowest J among the converged ones, else the
    # lowest J). The initial total time N·τ₀ decides which local minimum the iterations end in on problems
    # with several (a swing-up has one per number of pumps): on the pendulum of benchmarks/zoo.py the default
    # τ₀ = τ_max/2 alone ends 5-44 % above the best of the three at 4 of 8 cases (docs/solver.md). The short start
    # 0.1·τ_max (1 s of the zoo's 10 s budget) is the only one from which the two-link arm's minimum-time plan is
    # found on the zoo's N = 100 grid (w_t/w_e = ∞: J 0.615 against 1.002 from the others; IPOPT 0.6147); with the
    # starts' loose stall test it adds ~10 % to the zoo's median iterations at finite ratios (480.5 → 528) and
    # raises no case's J. () = one start.
    tau_starts: tuple = (0.1, 0.3, 0.8)
    # A default control guess (U0 not given) at which ∂J/∂u vanishes (max_t,j |∂J/∂u_tj|·width_j < saddle_tol·|J|:
    # a symmetric start, e.g. a unicycle at rest with its target beside it) is a saddle no gradient-based step
    # leaves; it is moved by saddle_offset of the box's half-width on every control first
    saddle_tol: float = 1e-9
    saddle_offset: float = 0.01
    warm_start: bool = False           # Algorithm 1 step 1: DDP on eq. (10) with τ fixed first
    w_e1: float = 1e-2
    w_f1: float = 5000.0
    warm_start_max_iter: int = 200
    backend: str = "auto"              # "auto" (compiled backward/forward pass when available) or "numpy"
    verbose: bool = False
    callback: Callable | None = None   # called with (iteration record, result-so-far dict) per iteration

    def __post_init__(self) -> None:
        """Reject values that would make the solver run nothing or compare against NaN (naming them)."""
        def count(name: str, minimum: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
                raise ValueError(f"{name} must be an integer >= {minimum}, got {v!r}")

        def real(name: str, positive: bool, infinite: bool = False) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or math.isnan(v) \
                    or (math.isinf(v) and not infinite) or v < 0 or (positive and v == 0):
                what = "a number" if infinite else "a finite number"
                raise ValueError(f"{name} must be {what} {'> 0' if positive else '>= 0'}, got {v!r}")

        for name in ("max_iter", "barrier_max_iter", "barrier_polish_iter", "stall_window", "warm_start_max_iter"):
            count(name, 1)
        starts = np.asarray(self.tau_starts, dtype=np.float64)
        if starts.ndim != 1 or not np.all(np.isfinite(starts)) or np.any(starts <= 0) or np.any(starts > 1):
            raise ValueError(f"tau_starts must be a sequence of fractions of tau_max in (0, 1], got {self.tau_starts!r}")
        if not 0 <= self.saddle_offset < 1:
            raise ValueError(f"saddle_offset must be in [0, 1), got {self.saddle_offset!r}")
        for name in ("tol_grad", "tol_fun", "tol_stall", "tol_stall_start", "tol_probe", "mu_min", "z_min",
                     "saddle_tol"):
            real(name, positive=False)
        real("mu_init", positive=False)  # 0: start unregularized (exact Newton steps; the LQ test)
        for name in ("reg_u", "reg_floor", "w_e1", "w_f1"):
            real(name, positive=True)
        for name in ("mu_max", "mu_converge_max"):
            real(name, positive=True, infinite=True)
        real("mu_factor", positive=True)
        if self.mu_factor <= 1:
            raise ValueError(f"mu_factor must be > 1, got {self.mu_factor!r}")
        if self.mu_init > self.mu_max:
            raise ValueError(f"mu_init must be <= mu_max={self.mu_max:g}, got {self.mu_init!r}")
        alphas = np.asarray(self.alphas, dtype=np.float64)
        if alphas.ndim != 1 or alphas.size == 0 or not np.all(np.isfinite(alphas)) or np.any(alphas <= 0):
            raise ValueError(f"alphas must be a non-empty sequence of positive step sizes, got {self.alphas!r}")
        for name, allowed in (("regularization", ("normalized", "fixed", "scaled")), ("barrier", ("auto", "on", "off")),
                              ("backend", ("auto", "numpy"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        weights = np.asarray(self.barrier_schedule, dtype=np.float64)
        if weights.ndim != 1 or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
            raise ValueError(f"barrier_schedule must be a sequence of positive weights, got {self.barrier_schedule!r}")
        if self.callback is not None and not callable(self.callback):
            raise TypeError(f"callback must be callable, got {self.callback!r}")


@dataclasses.dataclass
class IterationRecord:
    iteration: int
    cost: float
    mu: float
    alpha: float
    expected: float
    actual: float
    grad_norm: float
    qp_iterations: int
    backward_failures: int
    accepted: bool
    time_s: float
    barrier: float = 0.0               # the stage's barrier weight (0: the problem itself)


@dataclasses.dataclass
class SolveResult:
    """A plan and how it was found. X (N+1, n), U (N, m), T (N,), k (N, m+1), K (N, m+1, n)."""

    X: np.ndarray
    U: np.ndarray
    T: np.ndarray
    k: np.ndarray
    K: np.ndarray
    cost: float
    energy: float
    time: float
    terminal_error: float
    converged: bool
    reason: str
    iterations: int
    solve_time_s: float                # the solve alone (kernel loading is in load_time_s)
    history: list
    warm_start: "SolveResult | None" = None
    stages: list = dataclasses.field(default_factory=list)  # interior-point stages: barrier, iterations, cost, reason
    problem: Problem | None = dataclasses.field(default=None, repr=False, compare=False)
    load_time_s: float = 0.0           # loading the compiled solver kernels (numba's cache) in this solve: the
    #                                    first solve in a process only
    starts: list = dataclasses.field(default_factory=list)  # cold starts (SolverOptions.tau_starts): tau0, J,
    #                                    iterations, converged of each; iterations above counts them all
    violation: float = math.nan        # obstacles (planners.constrained): max r² − ‖p − center‖² over the step
    #                                    states (≤ 0 outside every obstacle); NaN for a problem without them
    outer: list = dataclasses.field(default_factory=list)  # the augmented Lagrangian's outer iterations
    stalled: bool = False              # stopped by the stall-and-probe test (SolverOptions.tol_stall, tol_stall_start), or
    #                                    at μ = mu_max on the probe's word, where that test is on: a first-order
    #                                    point, but possibly a poorer local minimum (a cold multi-start solve then
    #                                    also runs the interior-point stages from its best start, SolverOptions.barrier)
    mu: float = math.nan               # the Levenberg-Marquardt μ of the last backward pass that succeeded (the
    #                                    damping the problem needed near this plan; a real-time re-plan,
    #                                    planners.realtime, starts one notch below it)

    @functools.cached_property
    def kkt_residual(self) -> float:
        """planners.optimality.kkt_residual of the returned plan (0 at a KKT point); computed on first
        use, so solves that never ask (MPC re-plans every step) do not pay for its adjoint pass."""
        return math.nan if self.problem is None else kkt_residual(self.problem, self.U, self.T, self.X)

    @functools.cached_property
    def integration_error(self) -> float:
        """planners.optimality.integration_error: ‖x_N − x̃_N‖ against the plan rolled out with every step
        split in 16 (a check that the Taylor steps are accurate enough for J to be the physical cost);
        computed on first use."""
        if self.problem is None:
            return math.nan
        from planners.optimality import integration_error

        return integration_error(self.problem, self.U, self.T, self.X)

    def summary(self) -> str:
        ws = f", warm start {self.warm_start.iterations} it" if self.warm_start is not None else ""
        if self.stages:
            ws += f", {len(self.stages)} interior-point stages {sum(st['iterations'] for st in self.stages)} it"
        if len(self.starts) > 1:
            ws += f", best of {len(self.starts)} starts (τ₀ = {self.time / max(len(self.T), 1):.3g} s mean step)"
        if self.outer:
            ws += f", {len(self.outer)} augmented-Lagrangian rounds, obstacle violation {self.violation:.1e}"
        ie = self.integration_error
        if ie > max(10 * self.terminal_error, 1e-3):
            ws += (f"; WARNING: the Taylor steps are inaccurate here (end state {ie:.2g} from the sub-stepped rollout, "
                   f"terminal error {self.terminal_error:.2g}): J is the discretized problem's, not the physical one; "
                   f"lower tau_max or raise the order")
        return (f"J = {self.cost:.6g}  energy = {self.energy:.6g}  time = {self.time:.4g} s  "
                f"|x_N − x_target| = {self.terminal_error:.3g}  KKT residual = {self.kkt_residual:.2g}  "
                f"{self.iterations} iterations{ws}  {self.solve_time_s:.3g} s  "
                f"{'converged' if self.converged else 'NOT converged'} ({self.reason})")


def _check_initial(problem: Problem, U0, T0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, T, X) of the initial guess, checked (shapes, finiteness, bounds, a finite rollout X)."""
    t = problem.task
    N, m = t.horizon, t.m
    U = np.array(np.clip(t.u_ref, t.u_lower, t.u_upper) if U0 is None else U0, dtype=np.float64)
    if U.ndim == 1 and U0 is None:
        U = np.tile(U, (N, 1))
    T = np.array(np.full(N, t.tau_init) if T0 is None else T0, dtype=np.float64)
    if U.shape != (N, m):
        raise ValueError(f"U0 must have shape ({N}, {m}), got {U.shape}")
    if T.shape != (N,):
        raise ValueError(f"T0 must have shape ({N},), got {T.shape}")
    if not np.all(np.isfinite(U)):
        raise ValueError("U0 must be finite")
    if not np.all(np.isfinite(T)):
        raise ValueError("T0 must be finite")
    if np.any(U < t.u_lower) or np.any(U > t.u_upper):
        raise ValueError(f"U0 must lie inside the control box [{t.u_lower}, {t.u_upper}]")
    if np.any(T < 0) or np.any(T > t.tau_max):
        raise ValueError(f"T0 must lie in [0, tau_max={t.tau_max}], got values in [{T.min()}, {T.max()}]")
    with np.errstate(all="ignore"):
        X = problem.flow.rollout(t.x_start, U, T)
    bad = np.nonzero(~np.all(np.isfinite(X), axis=1))[0]
    if bad.size:
        raise ValueError(f"the initial guess does not give a finite trajectory from x_start = "
                         f"{np.array2string(t.x_start, precision=4)}: the state is not finite from step {bad[0]} on")
    return U, T, X


def solve(problem: Problem, U0=None, T0=None, options: SolverOptions | None = None, **option_overrides) -> SolveResult:
    """Algorithm 1. U0 defaults to u_ref clipped into the box (0 for the car, hover for the quadcopter; moved
    off a saddle, see SolverOptions.saddle_tol), T0 to τ_init (τ_max/2) and, when T0 is not given, also to
    the other starts of SolverOptions.tau_starts, keeping the best plan. With options.warm_start, first
    minimize eq. (10) with τ fixed at T0."""
    if not isinstance(problem, Problem):
        hint = " (a Task: use Problem.from_task(task))" if type(problem).__name__ == "Task" else ""
        raise TypeError(f"solve takes a planners.Problem, got {type(problem).__name__}{hint}")
    if options is not None and not isinstance(options, SolverOptions):
        raise TypeError(f"options must be a SolverOptions, got {type(options).__name__}")
    unknown = sorted(set(option_overrides) - {f.name for f in dataclasses.fields(SolverOptions)})
    if unknown:
        raise TypeError(f"unknown solver option(s) {unknown}; see planners.SolverOptions")
    options = dataclasses.replace(options or SolverOptions(), **option_overrides)
    U, T, X0 = _check_initial(problem, U0, T0)
    load = _load_kernels(options, problem.flow)
    start = time.perf_counter()
    note = ""
    if U0 is None:
        U, note = _break_symmetry(problem, U, T, X0, options)
    task = problem.task
    taus = [float(T[0])] if T0 is not None or problem.warm_start else \
        list(dict.fromkeys([task.tau_init] + [f * task.tau_max for f in options.tau_starts]))
    explore = len(taus) > 1
    runs = [_solve_from(problem, U, T if T0 is not None else np.full(task.horizon, tau0), options, stall=explore)
            for tau0 in taus]
    pool = [i for i, r in enumerate(runs) if r.converged] or list(range(len(runs)))
    best = min(pool, key=lambda i: runs[i].cost)
    if explore and runs[best].stalled and not runs[best].stages:
        # the starts stop on the loose stall test (tol_stall_start): enough to tell the basins apart; the best
        # one is then finished from where it stopped with the polish's tolerance (tol_stall)
        runs[best] = _finish(problem, runs[best], options)
        if runs[best].stalled and _barrier_mode(options, problem) == "fallback":
            # still stalled, at a first-order point that may be a poorer local minimum: the zoo's cart-pole at
            # w_t/w_e = 3 stalls at 35.247 from τ₀ = τ_max/2, the interior-point stages from the same start reach
            # 35.201 (IPOPT 35.203); they are one more start, from the best one
            warm = runs[best].warm_start
            U_best = warm.U if warm is not None else U
            runs[best] = _better_of(runs[best], _interior_point(problem, U_best, np.full(task.horizon, taus[best]),
                                                                options))
            runs[best].warm_start = warm
    result = runs[best]
    if len(runs) > 1:
        result.starts = [{"tau0": tau0, "J": r.cost, "iterations": r.iterations, "converged": r.converged}
                         for tau0, r in zip(taus, runs)]
        result.iterations = sum(r.iterations for r in runs)
        result.reason += f"; best of {len(runs)} starts (τ₀ = {taus[best]:.4g} s)"
    result.reason += note
    result.solve_time_s = time.perf_counter() - start
    result.load_time_s = load
    return result


def _finish(problem: Problem, start: SolveResult, options: SolverOptions) -> SolveResult:
    """A start that stopped on the loose stall test, continued from its plan with the tight one (tol_stall);
    the continuation replaces it when it converged and did not end higher (an unconverged continuation leaves
    the stalled start, which solve() then hands on to the interior-point stages: the zoo's two-link arm at
    w_t/w_e = 3, case B, ran out of iterations 0.07 % above the optimum the stages find). Iterations count both
    parts, the history both when the continuation is kept."""
    more = _ddp(problem, start.U, start.T, options, fixed_tau=False, stall=options.tol_stall)
    if not more.converged or more.cost > start.cost:
        start.iterations += more.iterations
        return start
    more.iterations += start.iterations
    more.history = start.history + more.history
    more.warm_start = start.warm_start
    return more


def _solve_from(problem: Problem, U: np.ndarray, T: np.ndarray, options: SolverOptions,
                stall: bool = False) -> SolveResult:
    """One start: the warm start of eq. (10) if asked for, then the box-QP iterations and/or the
    interior-point stages (SolverOptions.barrier). stall: the box-QP iterations also stop on the
    stall-and-probe test (one start of a cold multi-start solve)."""
    warm = None
    if options.warm_start and not problem.warm_start:
        ws_problem = problem.for_warm_start(options.w_e1, options.w_f1)
        warm = _ddp(ws_problem, U, T, dataclasses.replace(options, max_iter=options.warm_start_max_iter), fixed_tau=True)
        U = warm.U
    mode = _barrier_mode(options, problem)
    if mode == "first":
        result = _interior_point(problem, U, T, options)
    else:
        # in a multi-start solve the box-QP iterations also stop on the stall-and-probe test: without it they run
        # on to max_iter at a first-order point where μ stays above mu_converge_max (the double integrator of
        # benchmarks/zoo.py at w_t/w_e = 0.33: J to 7 digits after 45 iterations, then 955 more, then the
        # fallback). A single start keeps running: a stall there can be a poorer local minimum (cartpole_problem(1)
        # from τ₀ = τ_max/2 stalls 0.4 % above IPOPT, the fallback after max_iter reaches it), and the interior-point
        # stages after every stall would triple the paper's iteration counts (car 0.33: 104 → 312, same J)
        result = _ddp(problem, U, T, options, fixed_tau=problem.warm_start,
                      stall=options.tol_stall_start if stall and not problem.warm_start else None)
        if mode == "fallback" and not result.converged:
            result = _better_of(result, _interior_point(problem, U, T, options))
    result.warm_start = warm
    return result


def _break_symmetry(problem: Problem, U: np.ndarray, T: np.ndarray, X: np.ndarray,
                    opt: SolverOptions) -> tuple[np.ndarray, str]:
    """(U, note): the default guess (rolled out to X) moved by opt.saddle_offset of the half-width of the box
    on every control when ∂J/∂u vanishes there (SolverOptions.saddle_tol), else unchanged."""
    if opt.saddle_offset == 0 or problem.warm_start:
        return U, ""
    from planners.optimality import cost_gradient

    task = problem.task
    G = cost_gradient(problem, U, T, X)[:, :-1]
    width = task.u_upper - task.u_lower
    if float(np.max(np.abs(G) * width)) >= opt.saddle_tol * max(abs(problem.cost(X, U, T)), 1e-300):
        return U, ""
    moved = np.clip(U + opt.saddle_offset * 0.5 * width, task.u_lower, task.u_upper)
    return moved, f"; the default control guess was a saddle (∂J/∂u = 0): moved by {opt.saddle_offset:g} of the half-box"


def _load_kernels(options: SolverOptions, flow) -> float:
    """Seconds spent loading the compiled backward pass (0 with the numpy backend or once loaded)."""
    if options.backend != "auto" or flow.backend != "c":
        return 0.0
    from planners.kernels import warm_up

    return warm_up()


def _barrier_mode(opt: SolverOptions, problem: Problem) -> str:
    """"first" (interior-point stages, then box-QP iterations), "fallback" (box-QP iterations, and the
    stages from the same start if those do not converge) or "never"."""
    if opt.barrier not in ("auto", "on", "off"):
        raise ValueError(f"barrier must be 'auto', 'on' or 'off', got {opt.barrier!r}")
    if problem.warm_start or problem.barrier > 0 or opt.barrier == "off" or not opt.barrier_schedule:
        return "never"
    if opt.barrier == "on" or problem.task.w_e == 0.0:
        return "first"
    return "fallback"


def _better_of(box_qp: SolveResult, interior: SolveResult) -> SolveResult:
    """The better plan of a box-QP solve (unconverged, or stalled) and an interior-point solve from the same
    start: the lower J, except that a converged plan is not replaced by an unconverged one (the rule the
    multi-start applies between starts); iterations count both, the reason says what happened."""
    if interior.cost < box_qp.cost and (interior.converged or not box_qp.converged):
        best, note = interior, f"interior-point fallback kept: box-QP iterations ended at J = {box_qp.cost:.10g} ({box_qp.reason})"
    else:
        best, note = box_qp, f"box-QP plan kept: the interior-point fallback ended at J = {interior.cost:.10g}"
    best.iterations = box_qp.iterations + interior.iterations
    best.reason += "; " + note
    return best


def _interior_point(problem: Problem, U: np.ndarray, T: np.ndarray, opt: SolverOptions) -> SolveResult:
    """BO-DDP on the barrier problems of opt.barrier_schedule (each from the previous plan), then rule (11)
    and at most opt.barrier_polish_iter box-QP iterations on the problem itself. Inside the open box the
    feedback of a control near its bound is tempered by the barrier's curvature instead of being clipped
    by the forward pass, which is what breaks the active-set iterations at w_e = 0 (README)."""
    task = problem.task
    width = task.u_upper - task.u_lower
    U = np.clip(U, task.u_lower + 1e-3 * width, task.u_upper - 1e-3 * width)
    T = np.clip(T, 1e-3 * task.tau_max, (1 - 1e-3) * task.tau_max)
    budget, history, stages = opt.max_iter, [], []
    stage_opt = dataclasses.replace(opt, mu_converge_max=math.inf)
    for weight in opt.barrier_schedule:
        if budget <= 1:
            break
        r = _ddp(problem.with_barrier(weight), U, T,
                 dataclasses.replace(stage_opt, max_iter=min(opt.barrier_max_iter, budget - 1)), fixed_tau=False)
        budget -= r.iterations
        history += r.history
        stages.append({"barrier": weight, "iterations": r.iterations, "cost": r.cost, "reason": r.reason})
        U, T = r.U, r.T
    polish_cap = max(1, min(opt.barrier_polish_iter, budget))
    T_rule = task.apply_tau_rule(T)
    with np.errstate(all="ignore"):
        if not np.all(np.isfinite(problem.flow.rollout(task.x_start, U, T_rule))):
            T_rule = T   # zeroing the short steps sends this plan's rollout to NaN (measured on the acrobot): polish
            #              from the stage's plan; the polish's forward passes apply rule (11) step by step
    result = _ddp(problem, U, T_rule, dataclasses.replace(opt, max_iter=polish_cap), fixed_tau=False,
                  stall=opt.tol_stall)
    if not result.converged and result.iterations == polish_cap:
        result.reason = f"polish iteration limit ({polish_cap}) after {len(stages)} interior-point stages"
    result.iterations += sum(st["iterations"] for st in stages)
    result.history = history + result.history
    result.stages = stages
    return result


def _passes(backend: str, flow):
    """The backward and forward pass implementations: compiled (numba + the flow's C kernel) or numpy."""
    if backend not in ("auto", "numpy"):
        raise ValueError(f"backend must be 'auto' or 'numpy', got {backend!r}")
    if backend == "numpy" or flow.backend != "c":
        return backward_pass, forward_pass
    from planners.kernels import backward_pass_nb

    def backward(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu, second_order, reg, scaled):
        ok, k, K, dV, qp, failed, Vx = backward_pass_nb(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, np.ascontiguousarray(lower),
                                                        np.ascontiguousarray(upper), float(mu), bool(second_order),
                                                        np.ascontiguousarray(reg, dtype=np.float64), bool(scaled))
        return BackwardResult(ok, k, K, dV, qp, failed, Vx)

    def forward(flow, *args):
        return flow.forward_pass(*args)

    return backward, forward


def _header() -> str:
    return (f"{'iter':>5} {'cost':>14} {'grad':>10} {'mu':>9} {'alpha':>7} {'dV_exp':>10} {'dV':>10} "
            f"{'qp_it':>6} {'bp_fail':>7}")


def _ddp(problem: Problem, U: np.ndarray, T: np.ndarray, opt: SolverOptions, fixed_tau: bool,
         stall: float | None = None) -> SolveResult:
    """BO-DDP iterations from (U, T); `stall` (a relative J tolerance; None: off) adds the stall-and-probe
    stopping test: J improved by less than stall·|J| over stall_window iterations and the descent probe finds
    no better projected-gradient step."""
    task, flow = problem.task, problem.flow
    n, m, N = task.n, task.m, task.horizon
    start = time.perf_counter()
    interior = problem.barrier > 0  # stay strictly inside the box; no rule (11) (τ > 0 throughout)
    if interior:
        shrink = 1e-9 * (task.u_upper - task.u_lower)
        u_lo, u_hi, tau_min = task.u_lower + shrink, task.u_upper - shrink, 0.0
    else:
        u_lo, u_hi, tau_min = task.u_lower, task.u_upper, (0.0 if fixed_tau else task.tau_min)
    X = flow.rollout(task.x_start, U, T)
    J = problem.cost(X, U, T)
    mu, dmu = opt.mu_init, 1.0
    history: list[IterationRecord] = []
    k_ff = np.zeros((N, m + 1))
    K_fb = np.zeros((N, m + 1, n))
    converged, reason, stalled = False, "iteration limit", False
    mu_ok = math.nan
    derivatives_stale = True
    run_backward, run_forward = _passes(opt.backend, flow)
    reg, scaled = _regularization(opt, task)
    run_backward = functools.partial(run_backward, second_order=opt.second_order, reg=reg, scaled=scaled)
    if opt.verbose:
        print(_header())
    it = 0
    for it in range(1, opt.max_iter + 1):
        t_iter = time.perf_counter()
        if derivatives_stale:
            _, Fz, Fzz = flow.derivatives(X[:-1], U, T)
            lz, lzz = problem.stage_derivatives(U, T, X)
            Vx_N, Vxx_N = problem.terminal_derivatives(X[-1])
            tau_lo, tau_hi, lower, upper = _step_bounds(task, U, T, fixed_tau, interior)
            derivatives_stale = False
        # backward pass, raising μ until every free block is positive definite
        failures = 0
        while True:
            bp = run_backward(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu)
            if bp.ok:
                break
            failures += 1
            mu, dmu = raise_mu(mu, dmu, opt)
            if mu > opt.mu_max:
                break
        if not bp.ok:
            reason = f"regularization exceeded mu_max={opt.mu_max:g} in the backward pass"
            break
        mu_ok = mu
        grad = float(np.mean(np.max(np.abs(bp.k) / (np.abs(np.concatenate([U, T[:, None]], 1)) + 1.0), axis=1)))
        if grad < opt.tol_grad and mu < opt.mu_converge_max:
            k_ff, K_fb = bp.k, bp.K
            converged, reason = True, "small gradient"
            history.append(IterationRecord(it, J, mu, 0.0, 0.0, 0.0, grad, bp.qp_iterations, failures, False,
                                           time.perf_counter() - t_iter, problem.barrier))
            break
        accepted, expected, actual = False, 0.0, 0.0
        for alpha in opt.alphas:
            Xn, Un, Tn = run_forward(flow, task.x_start, X, U, T, bp.k, bp.K, alpha, u_lo, u_hi, tau_lo, tau_hi, tau_min)
            if not np.all(np.isfinite(Xn)):
                continue
            Jn = problem.cost(Xn, Un, Tn)
            expected = -(alpha * bp.dV[0] + alpha**2 * bp.dV[1])
            actual = J - Jn
            z = actual / expected if expected > 0 else math.copysign(1.0, actual)
            if z > opt.z_min and actual > 0:
                accepted = True
                break
        rec = IterationRecord(it, J, mu, alpha if accepted else 0.0, expected, actual if accepted else 0.0, grad,
                              bp.qp_iterations, failures, accepted, 0.0, problem.barrier)
        if accepted:
            mu, dmu = lower_mu(mu, dmu, opt)
            rel = (J - Jn) / max(abs(J), 1e-300)
            X, U, T, J = Xn, Un, Tn, Jn
            k_ff, K_fb = bp.k, bp.K
            derivatives_stale = True
            rec.cost = J
        else:
            mu, dmu = raise_mu(mu, dmu, opt)
        if opt.reseed_zero_steps and not fixed_tau and not interior and _reseed_zero_steps(problem, X, U, T, bp.Vx):
            derivatives_stale = True  # u changed on τ = 0 steps only: X and J are unchanged
        rec.time_s = time.perf_counter() - t_iter
        history.append(rec)
        if opt.verbose:
            print(f"{it:5d} {rec.cost:14.8g} {grad:10.3e} {rec.mu:9.2e} {rec.alpha:7.4f} {expected:10.3e} "
                  f"{rec.actual:10.3e} {rec.qp_iterations:6d} {failures:7d}")
        if opt.callback is not None:
            opt.callback(rec)
        if accepted and rel < opt.tol_fun and mu < opt.mu_converge_max:
            converged, reason = True, "small cost improvement"
            break
        if accepted and expected < opt.tol_fun * abs(J) and mu < opt.mu_converge_max:
            converged, reason = True, "small expected reduction"
            break
        if mu > opt.mu_max:
            # every step was rejected while μ grew from its last value to μ_max: at a minimum the remaining
            # decrease is below round-off; tell that from a stall elsewhere with the descent probe
            gain = descent_probe(problem, U, T, X) if not problem.warm_start else math.inf
            if gain < opt.tol_probe:
                converged, stalled = True, stall is not None   # the probe's word only, like the stall test's
                reason = (f"no acceptable step at a first-order minimum: μ reached mu_max={opt.mu_max:g} and the best "
                          f"projected-gradient step gains {gain:.1e}")
            else:
                reason = f"regularization exceeded mu_max={opt.mu_max:g} (no acceptable step)"
            break
        W = opt.stall_window
        if stall is not None and it > W and history[-W - 1].cost - J < stall * abs(J):
            gain = descent_probe(problem, U, T, X)
            if gain < opt.tol_probe:
                converged = True
                reason = (f"stalled at a first-order minimum: J improved by < {stall:g} (relative) over {W} "
                          f"iterations and the best projected-gradient step gains {gain:.1e}")
                stalled = True
                break
    if history and history[-1].accepted:
        k_ff, K_fb = _final_gains(problem, X, U, T, opt, fixed_tau, run_backward, mu, k_ff, K_fb)
    d = X[-1] - task.x_target
    return SolveResult(X=X, U=U, T=T, k=k_ff, K=K_fb, cost=J, energy=float(np.sum(task.energy(U, T))),
                       time=float(np.sum(T)), terminal_error=float(np.sqrt(d @ d)), converged=converged,
                       reason=reason, iterations=it, solve_time_s=time.perf_counter() - start, history=history,
                       problem=problem, mu=mu_ok, stalled=stalled)


def raise_mu(mu: float, dmu: float, opt: SolverOptions) -> tuple[float, float]:
    """(μ, δμ) after a failed backward pass or a rejected step: Tassa's schedule, δμ itself grows."""
    dmu = max(dmu * opt.mu_factor, opt.mu_factor)
    return max(mu * dmu, opt.mu_min), dmu


def lower_mu(mu: float, dmu: float, opt: SolverOptions) -> tuple[float, float]:
    """(μ, δμ) after an accepted step; μ below mu_min becomes 0 (unregularized Newton steps)."""
    dmu = min(dmu / opt.mu_factor, 1.0 / opt.mu_factor)
    return (mu * dmu if mu * dmu > opt.mu_min else 0.0), dmu


def _regularization(opt: SolverOptions, task) -> tuple[np.ndarray, bool]:
    """The diagonal D of the regularization μ·D (see SolverOptions.regularization) and whether
    |diag Q_ûû| is added to it at every step."""
    m = task.m
    if opt.regularization == "normalized":
        return np.r_[(task.tau_max / (task.u_upper - task.u_lower)) ** 2, 1.0], False
    if opt.regularization == "fixed":
        return np.r_[np.full(m, opt.reg_u), 1.0], False
    if opt.regularization == "scaled":
        return np.full(m + 1, opt.reg_floor), True
    raise ValueError(f"regularization must be 'normalized', 'fixed' or 'scaled', got {opt.regularization!r}")


def _step_bounds(task, U, T, fixed_tau: bool, interior: bool = False, keep: float = 0.01):
    """Per-step τ bounds (trust region ∩ [0, τ_max], or τ fixed) and the box of δû = [δu, δτ] for the QP.
    interior: a step may close at most 1 − keep of the distance to any bound (fraction to the boundary)."""
    if fixed_tau:
        tau_lo, tau_hi = T.copy(), T.copy()
    else:
        tau_lo = np.maximum(T - task.tau_trust, keep * T if interior else 0.0)
        tau_hi = np.minimum(T + task.tau_trust, task.tau_max - keep * (task.tau_max - T) if interior else task.tau_max)
    u_lo, u_hi = task.u_lower, task.u_upper
    if interior:
        u_lo, u_hi = u_lo + keep * (U - u_lo), u_hi - keep * (u_hi - U)
    lower = np.concatenate([u_lo - U, (tau_lo - T)[:, None]], axis=1)
    upper = np.concatenate([u_hi - U, (tau_hi - T)[:, None]], axis=1)
    return tau_lo, tau_hi, lower, upper


def _final_gains(problem, X, U, T, opt, fixed_tau, run_backward, mu, k_ff, K_fb):
    """k and K of a backward pass about the returned trajectory (the last accepted step moved it away
    from the one the latest gains were computed on); the feedback policy linearizes about X."""
    task = problem.task
    _, Fz, Fzz = problem.flow.derivatives(X[:-1], U, T)
    lz, lzz = problem.stage_derivatives(U, T, X)
    Vx_N, Vxx_N = problem.terminal_derivatives(X[-1])
    _, _, lower, upper = _step_bounds(task, U, T, fixed_tau, problem.barrier > 0)
    mu = max(mu, opt.mu_min)
    for _ in range(60):
        bp = run_backward(Fz, Fzz, lz, lzz, Vx_N, Vxx_N, lower, upper, mu)
        if bp.ok:
            return bp.k, bp.K
        mu = max(mu * opt.mu_factor**2, 1e-6)
    return k_ff, K_fb


def _hamiltonian(problem: Problem, x, u, Vx_next):
    """H = l_τ + V_x⁺·f at τ = 0 (the rate of change of the cost-to-go when a zero step starts to grow),
    with its gradient in u. Returns (H, H_u) for a batch."""
    task = problem.task
    n, m = task.n, task.m
    _, Fz, Fzz = problem.flow.derivatives(x, u, np.zeros(len(x)))
    f = Fz[:, :, -1]                   # F_τ at τ = 0 is f(x, u)
    f_u = Fzz[:, :, n:n + m, -1]       # F_uτ at τ = 0 is ∂f/∂u
    d = u - task.u_ref
    H = task.w_e * np.sum(d * d, 1) + task.w_t + np.einsum("ki,ki->k", Vx_next, f)
    H_u = 2 * task.w_e * d + np.einsum("ki,kij->kj", Vx_next, f_u)
    return H, H_u


def _reseed_zero_steps(problem: Problem, X, U, T, Vx) -> bool:
    """On steps with τ = 0 the control has no effect on J; move it (in place) to lower the Hamiltonian
    H(x, u, V_x⁺) (V_x from the latest backward pass, one iteration old after an accepted step), so that where H < 0 the next backward pass sees a first-order reason to grow τ again.
    Without this, a step that reached τ = 0 almost never grows back (DESIGN.md). Returns whether U changed."""
    zero = np.nonzero(T == 0.0)[0]
    if zero.size == 0:
        return False
    task = problem.task
    x, u, v = X[zero], U[zero].copy(), Vx[zero + 1]
    H, H_u = _hamiltonian(problem, x, u, v)
    changed = False
    for _ in range(3):
        curvature = max(2 * task.w_e, 1e-8)
        trial = np.clip(u - H_u / curvature, task.u_lower, task.u_upper)
        H_t, H_u_t = _hamiltonian(problem, x, trial, v)
        better = H_t < H - 1e-12 * np.abs(H)
        if not better.any():
            break
        u[better], H[better], H_u[better] = trial[better], H_t[better], H_u_t[better]
        changed = True
    U[zero] = u
    return changed

