"""BO-DDP as a policy: open loop, DDP feedback, or receding horizon (MPC), with SB3's `predict` API.

    policy = BODDPPolicy(env, mode="feedback")
    mean, std = stable_baselines3.common.evaluation.evaluate_policy(policy, env)

`predict(observation)` acts on the observation it is handed, one row per env: the state, the target and
the step index are read from the observation [x, x − x_target, steps left / N] (the env's layout), with
randomized obstacles (`randomize_obstacles=True`) the episode's obstacles from its [c − p, r] entries
too, and each env index keeps its own plan. The env given to the constructor supplies the task (model, weights,
bounds, horizon) and the action wrappers: actions come back in the action space of that env, normalized
behind `NormalizedAction`, rescaled behind `RescaleAction` (`bo_ddp_gym.wrappers.physical_to_env_action`).

Float32 and the float64 side channel: the observation rounds the state to float32 (relative error
≤ 6e-8). A plan from a state rounded that way is a different solve, and the solver's own stopping
tolerance then decides the plan (measured, car, noise σ = 0.02, random start: feedback returns 4 % apart,
MPC 0.2 %; the float32 rounding itself costs ~5e-6 relative in feedback from the paper's start). So where
the policy holds the env that produced an observation row (a Gymnasium env, its wrappers, DummyVecEnv or
SyncVectorEnv env i) and that env's float64 state, step index and target round to exactly that row, the
policy uses the env's float64 values; for any other observation (another env, an env in another process,
a stored dataset, `exact_state=False`) it uses the observation, with the start and the target snapped to
the task's float64 values where they agree to float32 precision. `action(state, k, target)` is the
float64 entry point for callers that hold the exact state.
"""
from __future__ import annotations

import dataclasses
import time

import gymnasium as gym
import numpy as np

from bo_ddp_gym.envs.layouts import decode
from bo_ddp_gym.tasks import Obstacle
from bo_ddp_gym.wrappers import physical_to_env_action
from planners.problem import Problem
from planners.constrained import carried_multipliers, solve_constrained
from planners.realtime import positive_seconds, real_time_iteration, warm_start_nominal
from planners.solver import SolveResult, SolverOptions
from planners.warmcheck import WarmCheck, better

MODES = ("open_loop", "feedback", "mpc")
_EPS32 = float(np.finfo(np.float32).eps)


def _env_chains(env) -> list:
    """One local Gymnasium env (with its wrappers) per env index of `env`: a Gymnasium env, a Gymnasium
    vector env, or an SB3 VecEnv (wrappers like VecNormalize and VecMonitor leave actions alone). Envs that
    live in other processes (SubprocVecEnv, AsyncVectorEnv) are rebuilt here from their spec, which lists
    their wrappers."""
    if isinstance(env, gym.Env):
        return [env]
    layer = env
    if hasattr(layer, "boddp_slots"):  # the native vector env: one slot view per env
        return layer.boddp_slots()
    while hasattr(layer, "venv"):  # SB3 VecEnvWrapper
        if layer.action_space != layer.venv.action_space:
            raise TypeError(f"BODDPPolicy cannot map actions through {type(layer).__name__}: it changes the action "
                            "space")
        layer = layer.venv
    if hasattr(layer, "boddp_slots"):  # make_sb3_vec_env: the native vector env behind SB3's API
        return layer.boddp_slots()
    if hasattr(layer, "envs"):     # DummyVecEnv, SyncVectorEnv
        return list(layer.envs)
    if hasattr(layer, "get_attr"):  # SubprocVecEnv, AsyncVectorEnv
        specs = layer.get_attr("spec")
        spaces = [layer.action_space] * len(specs)
        return [_rebuild(spec, space, i, type(layer).__name__) for i, (spec, space) in enumerate(zip(specs, spaces))]
    raise TypeError(f"BODDPPolicy needs a bo_ddp_gym environment or a vector env of them, got {type(env).__name__}")


def _rebuild(spec, action_space, index: int, kind: str) -> gym.Env:
    """A local copy of a remote env from its EnvSpec (the env and every wrapper with recorded arguments);
    wrappers without recorded arguments are skipped, which is safe only if they leave actions alone: the
    copy's action space must equal the remote one."""
    if spec is None:
        raise TypeError(f"env {index} of the {kind} was not made by gym.make, so its wrappers cannot be read in this "
                        "process; build the policy on one such env (same task and wrappers) instead")
    local = gym.make(dataclasses.replace(spec, additional_wrappers=()))
    for wrapper in spec.additional_wrappers:
        cls = gym.envs.registration.load_env_creator(wrapper.entry_point)
        if wrapper.kwargs is None:
            if issubclass(cls, gym.ActionWrapper):
                raise TypeError(f"cannot map planned actions through {wrapper.name} in env {index} of the {kind}: it "
                                "transforms actions and its arguments were not recorded")
            continue
        local = cls(local, **wrapper.kwargs)
    local._boddp_rebuilt = True  # a copy: its state is not the remote env's
    if local.action_space != action_space:
        raise TypeError(f"env {index} of the {kind}: the action space rebuilt from its spec ({local.action_space}) "
                        f"differs from the env's ({action_space})")
    return local


@dataclasses.dataclass
class _Slot:
    """What the policy remembers of one env index: its plan, the step the plan starts at, the last step acted on."""

    plan: SolveResult
    offset: int
    last_k: int
    obstacles: tuple = ()


class BODDPPolicy:
    """Plans with BO-DDP at the start of every episode and acts by `mode`:

    - open_loop: replay the planned U and 𝒯;
    - feedback: u = ū_k + K_k·(x − x̄_k) (the DDP gains, u rows), τ = τ̄_k, clipped to the box;
    - mpc: re-plan over the remaining steps at every step from the current state, warm-started from the
      previous plan shifted by the steps since and rolled out closed loop from the state with its gains
      (planners.realtime.warm_start_nominal: the better, by J, of that and the open-loop replay of the
      shifted controls; measured on the quadcopter at w_t/w_e = 199 under process noise σ = 0.1, 10
      episodes of 10 iterations per re-plan: mean J 2,852 against 8.4e6 from the open-loop replay, which
      diverged in 8 of them), at most `mpc_max_iter` iterations (box-QP iterations only: the interior-point
      stages of a w_e = 0 solve would first pull the plan off its bang-bang bounds); `planning_times`
      records each solve. real_time=True makes each re-plan a real-time iteration
      (planners.realtime.real_time_iteration: the shifted plan and its gains, `mpc_max_iter` iterations,
      default 1, μ carried from plan to plan); the default (False) solves every re-plan to convergence
      within mpc_max_iter (default 20) iterations. mpc_time_budget_ms (real_time only): a deadline per
      re-plan, counted from the observation (building the re-plan's task included): iterations continue,
      up to mpc_max_iter, while the next one is expected to end inside it (at least one always runs).
      mpc_check (full-solve MPC only; default None): a planners.warmcheck.WarmCheck that guards each warm
      re-plan against a trap of its warm start — where it fires (the re-plan's J rose above the previous
      plan's prediction, or it ends much farther from the target), the re-plan is solved cold from the
      state too and the better plan kept (`checked_replans`, `replaced_replans` count them; the re-plan's
      planning_times entry includes the cold solve). DAgger's labels use the same check by default; MPC
      does not: measured (benchmarks/mpc.py full+check, results/mpc/check, 20 noise seeds) it lowers
      closed-loop J only on the quadcopter at w_t/w_e = ∞ (−15 % at σ = 0.01), at ~20× the p90 re-plan
      time; on the car and the quadcopter at 199 no effect is resolved.

    env: a bo_ddp_gym env (possibly wrapped), a Gymnasium vector env or an SB3 VecEnv of them (all with the
    same task). Actions are float64 in the action space of that env (of each env index), inside its box.
    A step index that does not follow the last one seen for that env index (a new episode, `episode_start`,
    or a policy attached mid-episode) plans again from the observed state over the remaining steps.
    exact_state: use the float64 state of the env that produced an observation (module docstring); False
    acts on the float32 observation alone.
    obstacle_margin: plan around every ball with its radius grown by this much (a safety margin: a plan
    touches the obstacles it goes around, so under noise an episode can graze one); where the current
    state is closer than that, the margin of that ball shrinks to 90 % of the state's distance from it, so
    that a re-plan can always start. The env's collision check keeps the true radii.
    """

    def __init__(self, env, mode: str = "feedback", options: SolverOptions | None = None, warm_start: bool | None = None,
                 mpc_max_iter: int | None = None, exact_state: bool = True, real_time: bool = False,
                 obstacle_margin: float = 0.0, mpc_time_budget_ms: float | None = None,
                 mpc_check: WarmCheck | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mpc_check is not None:
            if not isinstance(mpc_check, WarmCheck):
                raise TypeError(f"mpc_check must be a WarmCheck or None, got {mpc_check!r}")
            if mode != "mpc" or real_time:
                raise ValueError(f"mpc_check needs mode='mpc' with real_time=False (a cold solve has no deadline), "
                                 f"got mode={mode!r}, real_time={real_time!r}")
        self.mpc_check = mpc_check
        self.checked_replans = 0    # warm re-plans that mpc_check flagged, so solved cold too
        self.replaced_replans = 0   # … whose cold plan was the better one
        if not (isinstance(obstacle_margin, (int, float, np.floating)) and np.isfinite(obstacle_margin)
                and obstacle_margin >= 0):
            raise ValueError(f"obstacle_margin must be finite and >= 0, got {obstacle_margin!r}")
        self.obstacle_margin = float(obstacle_margin)
        if not isinstance(real_time, (bool, np.bool_)):
            raise TypeError(f"real_time must be True or False, got {real_time!r}")
        if mpc_time_budget_ms is not None:
            if not real_time:
                raise ValueError("mpc_time_budget_ms needs real_time=True (a full-solve re-plan has no deadline)")
            if not positive_seconds(mpc_time_budget_ms):
                raise ValueError(f"mpc_time_budget_ms must be a finite number > 0, got {mpc_time_budget_ms!r}")
        self.mpc_time_budget_ms = None if mpc_time_budget_ms is None else float(mpc_time_budget_ms)
        if mpc_max_iter is None:
            mpc_max_iter = 1 if real_time else 20
        if isinstance(mpc_max_iter, bool) or not isinstance(mpc_max_iter, (int, np.integer)) or mpc_max_iter < 1:
            raise ValueError(f"mpc_max_iter must be an integer >= 1, got {mpc_max_iter!r}")
        chains = _env_chains(env)
        inners = [c.unwrapped for c in chains]
        for inner in inners:
            if not hasattr(inner, "task"):
                raise TypeError(f"BODDPPolicy needs a bo_ddp_gym environment, got {type(inner).__name__}")
        self.env = inners[0]
        for i, inner in enumerate(inners[1:], 1):
            if not _same_task(inner.task, self.env.task) or inner.order != self.env.order:
                raise ValueError(f"env {i} has another task than env 0: one BODDPPolicy plans for one task")
            if (getattr(inner, "layouts", None) is None) != (getattr(self.env, "layouts", None) is None):
                raise ValueError(f"env {i} randomizes its obstacles and env 0 does not (or the reverse): their "
                                 "observations differ")
        self.mode = mode
        self.options = options or SolverOptions()
        self.warm_start = (self.env.model.name == "quadcopter") if warm_start is None else warm_start
        self.mpc_max_iter = int(mpc_max_iter)
        self.real_time = bool(real_time)
        task = self.env.task
        flow = getattr(self.env, "planner_flow", None)   # the task's own model, whatever plant the env simulates
        self.problem = Problem.from_task(task, order=self.env.order) if flow is None else Problem(task, flow)
        self._to_env = [getattr(c, "to_env_action", None) or physical_to_env_action(c) for c in chains]
        # the envs whose float64 state may refine an observation (module docstring); rebuilt copies never step
        self._exact = [inner if exact_state and not getattr(c, "_boddp_rebuilt", False) else None
                       for c, inner in zip(chains, inners)]
        self._space = [(c.action_space.low.astype(np.float64), c.action_space.high.astype(np.float64)) for c in chains]
        self._low, self._high = self.env._low, self.env._high
        self._layouts = getattr(self.env, "layouts", None)  # randomized obstacles: decoded from each observation
        self._slots: dict[int, _Slot] = {}
        self._initial_plans: dict = {}  # (start, target, obstacles) → plan: the first solve is deterministic
        self.planning_times: list[float] = []

    @property
    def n_envs(self) -> int:
        """Env indices whose action mapping the policy knows (a batch of another size uses env 0's)."""
        return len(self._to_env)

    @property
    def plan(self) -> SolveResult | None:
        """The current plan of env index 0 (None before the first action)."""
        slot = self._slots.get(0)
        return None if slot is None else slot.plan

    def reset(self) -> None:
        """Forget every env's plan (the cache of initial plans is kept)."""
        self._slots.clear()

    # --- SB3 interface -------------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """(actions, state) as SB3 policies return: observation (obs_dim,) → action (m+1,), a batch
        (n_envs, obs_dim) → (n_envs, m+1), row i acting for env index i."""
        obs = np.asarray(observation)
        if obs.dtype.kind not in "fiu":
            raise TypeError(f"observation must be a real array, got dtype {obs.dtype}")
        n = self.env.task.n
        width = 2 * n + 1 + (0 if self._layouts is None else self._layouts.feature_size)
        single = obs.ndim == 1
        rows = obs.reshape(1, -1) if single else obs
        if rows.ndim != 2 or rows.shape[1] != width:
            raise ValueError(f"observation must have shape ({width},) or (n_envs, {width}), got {obs.shape}")
        if self.n_envs > 1 and rows.shape[0] != self.n_envs:
            raise ValueError(f"a batch of {rows.shape[0]} observations for a policy built on {self.n_envs} envs")
        starts = np.zeros(rows.shape[0], dtype=bool) if episode_start is None else \
            np.broadcast_to(np.asarray(episode_start, dtype=bool), (rows.shape[0],))
        actions = np.empty((rows.shape[0], self.env.task.m + 1))
        for i, row in enumerate(rows.astype(np.float64)):
            j = i if self.n_envs > 1 else 0
            x, k, target, obstacles = self._decode(row, self._exact[j])
            if starts[i]:
                self._slots.pop(i, None)
            low, high = self._space[j]
            actions[i] = np.clip(self._to_env[j](self.action(x, k, target, index=i, obstacles=obstacles)), low, high)
        return (actions[0] if single else actions), state

    def _decode(self, row: np.ndarray, env=None) -> tuple[np.ndarray, int, np.ndarray, tuple | None]:
        """(state, step index, target, obstacles) of one observation row: `env`'s float64 values if it
        produced the row, else the row's, the start and target snapped to the task's float64 values where
        they agree; obstacles None (the task's) unless the env randomizes them (then the row's layout)."""
        task = self.env.task
        n, N = task.n, task.horizon
        if not np.all(np.isfinite(row)):
            raise ValueError(f"observation must be finite, got {row}")
        left = row[2 * n] * N
        k = int(round(N - left))
        if not 0 <= k <= N or abs(N - left - k) > 1e-3:
            raise ValueError(f"observation's last entry (steps left / N) = {row[2 * n]!r} is not a step of the horizon "
                             f"N = {N}")
        x, d = row[:n], row[n:2 * n]
        if env is not None and env.k == k and np.array_equal(env._obs(), row.astype(np.float32)):
            return env.state.copy(), k, env.x_target.copy(), (None if self._layouts is None else env.obstacles)
        target = x - d
        if np.all(np.abs(target - task.x_target) <= 2 * _EPS32 * (np.abs(x) + np.abs(d)) + 1e-300):
            target = task.x_target
        if k == 0 and np.array_equal(x, task.x_start.astype(np.float32).astype(np.float64)):
            x = task.x_start
        obstacles = None
        if self._layouts is not None:
            L = self._layouts
            obstacles = decode(row[2 * n + 1:], x[L.indices], L.indices, len(L.nominal_radii))
        return x, k, target, obstacles

    # --- acting --------------------------------------------------------------------------
    def action(self, state, k: int, target=None, index: int = 0, obstacles=None) -> np.ndarray:
        """The physical action [u, τ] (float64, inside the task's box) at step k from `state` (n,), toward
        `target` (default the task's), among `obstacles` (Obstacle objects; default the task's: pass an
        episode's own, `env.obstacles`, when the env randomizes them), for env index `index`, planning
        where needed."""
        task = self.env.task
        x = np.asarray(state, dtype=np.float64)
        target = task.x_target if target is None else np.asarray(target, dtype=np.float64)
        obstacles = task.obstacles if obstacles is None else tuple(obstacles)
        if x.shape != (task.n,) or not np.all(np.isfinite(x)):
            raise ValueError(f"state must be a finite array of shape ({task.n},), got {x!r}")
        if not 0 <= k < task.horizon:
            raise ValueError(f"step index k must be in [0, {task.horizon}), got {k}")
        slot = self._slots.get(index)
        if slot is not None and obstacles != slot.obstacles and _same_layout(obstacles, slot.obstacles):
            obstacles = slot.obstacles  # decoded from float32 observations: the same layout, step after step
        same = slot is not None and slot.obstacles == obstacles
        follows = same and k == slot.last_k + 1 and k - slot.offset < len(slot.plan.T)
        repeats = same and k == slot.last_k
        if k == 0:
            key = (x.tobytes(), target.tobytes(), obstacles)
            if key not in self._initial_plans:
                self._initial_plans[key] = self._solve(x, target, 0, None, self.options.max_iter, self.warm_start,
                                                       obstacles)
            slot = _Slot(self._initial_plans[key], 0, 0, obstacles)
        elif not (follows or repeats):  # no plan for this episode yet: plan from here over the rest
            slot = _Slot(self._solve(x, target, k, None, self.options.max_iter, False, obstacles), k, k, obstacles)
        elif self.mode == "mpc" and follows:
            replan = self._real_time_iteration if self.real_time else self._checked_solve
            slot = _Slot(replan(x, target, k, slot, self.mpc_max_iter, False, obstacles), k, k, obstacles)
        slot.last_k = k
        self._slots[index] = slot
        p, j = slot.plan, k - slot.offset
        u, tau = p.U[j].copy(), float(p.T[j])
        if self.mode == "feedback":
            u = u + p.K[j, :-1] @ (x - p.X[j])
        return np.clip(np.concatenate([u, [tau]]), self._low, self._high)

    def _solve(self, x: np.ndarray, target: np.ndarray, k: int, shift_from: _Slot | None, max_iter: int,
               warm: bool, obstacles: tuple) -> SolveResult:
        """A plan over the remaining N − k steps from x; warm-started from `shift_from`'s plan shifted to k."""
        remaining = self.env.task.horizon - k
        task = self.env.task.remaining(remaining, x, target, self._planned(obstacles, x))
        problem = Problem(task, self.problem.flow)
        U0 = T0 = None
        j = 0 if shift_from is None else k - shift_from.offset
        t0 = time.perf_counter()
        if shift_from is not None:   # the shifted plan rolled out closed loop from x (or replayed, if better)
            _, U0, T0 = warm_start_nominal(problem, shift_from.plan, j)
        barrier = self.options.barrier if shift_from is None else "off"
        more = {} if shift_from is None else carried_multipliers(shift_from.plan, j)   # {} without obstacles
        plan = solve_constrained(problem, U0=U0, T0=T0, options=self.options, max_iter=max_iter, warm_start=warm,
                                 barrier=barrier, **more)  # solve() itself when the task has no obstacles
        self.planning_times.append(time.perf_counter() - t0)
        return plan

    def _checked_solve(self, x: np.ndarray, target: np.ndarray, k: int, shift_from: _Slot, max_iter: int,
                       warm: bool, obstacles: tuple) -> SolveResult:
        """A warm re-plan (`_solve` from `shift_from`), checked by mpc_check against a cold solve from x."""
        plan = self._solve(x, target, k, shift_from, max_iter, warm, obstacles)
        if self.mpc_check is None:
            return plan
        previous, j = shift_from.plan, k - shift_from.offset
        steps = np.clip(np.c_[previous.U[:j], previous.T[:j]], self._low, self._high)   # the actions taken (mpc)
        paid = float(np.sum(self.env.task.stage_cost(steps[:, :-1], steps[:, -1])))
        if not self.mpc_check.fires(plan, previous, paid):
            return plan
        cold = self._solve(x, target, k, None, self.options.max_iter, self.warm_start, obstacles)
        self.planning_times[-2:] = [sum(self.planning_times[-2:])]   # one entry per re-plan: warm + cold
        plan, replaced = better(plan, cold)
        self.checked_replans += 1
        self.replaced_replans += int(replaced)
        return plan

    def _planned(self, obstacles: tuple, x: np.ndarray) -> tuple:
        """The obstacles a plan from x avoids: the balls grown by obstacle_margin (less where x is nearer)."""
        if self.obstacle_margin == 0 or not obstacles:
            return obstacles
        out = []
        for ob in obstacles:
            if isinstance(ob, Obstacle):
                gap = float(np.linalg.norm(x[list(ob.indices)] - np.asarray(ob.center))) - ob.radius
                ob = Obstacle(ob.center, ob.radius + min(self.obstacle_margin, 0.9 * max(gap, 0.0)),
                              ob.indices)
            out.append(ob)
        return tuple(out)

    def _real_time_iteration(self, x: np.ndarray, target: np.ndarray, k: int, shift_from: _Slot, max_iter: int,
                             warm: bool, obstacles: tuple) -> SolveResult:
        """A re-plan over the remaining N − k steps from x by real-time iterations from `shift_from`'s plan."""
        t0 = time.perf_counter()
        task = self.env.task.remaining(self.env.task.horizon - k, x, target, self._planned(obstacles, x))
        problem, j = Problem(task, self.problem.flow), k - shift_from.offset
        carried = carried_multipliers(shift_from.plan, j)
        if carried:
            problem = problem.with_multipliers(carried["multipliers"], carried["penalty"])
        budget = None
        if self.mpc_time_budget_ms is not None:   # what is left of the deadline after building the task
            budget = max(1e-3 * self.mpc_time_budget_ms - (time.perf_counter() - t0), 1e-9)
        plan = real_time_iteration(problem, shift_from.plan, j, max_iter, self.options, time_budget_s=budget)
        self.planning_times.append(time.perf_counter() - t0)
        return plan


def _same_layout(a: tuple, b: tuple) -> bool:
    """Whether two obstacle layouts agree to the float32 precision of an observation's entries."""
    if len(a) != len(b) or any(p.indices != q.indices for p, q in zip(a, b)):
        return False
    return all(abs(p.radius - q.radius) <= 1e-6 * q.radius
               and np.all(np.abs(np.subtract(p.center, q.center)) <= 1e-6 * (1.0 + np.abs(q.center)))
               for p, q in zip(a, b))


def _same_task(a, b) -> bool:
    """Whether two tasks plan the same problem (model, weights, bounds, horizon; not the start)."""
    if a is b:
        return True
    scalars = ("horizon", "w_e", "w_t", "w_f", "tau_max", "tau_min", "tau_trust", "tau_init", "obstacles")
    arrays = ("x_target", "u_lower", "u_upper", "u_ref")
    return (a.model == b.model and all(getattr(a, s) == getattr(b, s) for s in scalars)
            and all(np.array_equal(getattr(a, s), getattr(b, s)) for s in arrays))
