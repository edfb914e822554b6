"""BO-DDP as a policy: open loop, DDP feedback, or receding horizon (MPC), with SB3's `predict` API.

    policy = BODDPPolicy(env, mode="feedback")
    mean, std = stable_baselines3.common.evaluation.evaluate_policy(policy, env)

The policy is built from the env's own task (model, weights, bounds, horizon, target) and reads the
exact float64 state from the env (the observation is rounded to float32), so it must be given the env
it acts in (a Gymnasium env, possibly wrapped, or a single-env SB3 VecEnv around it).
"""
from __future__ import annotations

import time

import numpy as np

from planners.problem import Problem
from planners.solver import SolveResult, SolverOptions, solve

MODES = ("open_loop", "feedback", "mpc")


def _inner_env(env):
    """The TimedControlEnv below wrappers or a one-env VecEnv."""
    if hasattr(env, "envs"):
        if len(env.envs) != 1:
            raise ValueError(f"BODDPPolicy drives one env; the VecEnv has {len(env.envs)}")
        env = env.envs[0]
    inner = env.unwrapped
    if not hasattr(inner, "task"):
        raise TypeError(f"BODDPPolicy needs a bo_ddp_gym environment, got {type(inner).__name__}")
    return inner


class BODDPPolicy:
    """Plans with BO-DDP at the start of every episode and acts by `mode`:

    - open_loop: replay the planned U and 𝒯;
    - feedback: u = ū_k + K_k·(x − x̄_k) (the DDP gains, u rows), τ = τ̄_k, clipped to the box;
    - mpc: re-plan over the remaining steps at every step from the current state, warm-started from the
      shifted previous plan, at most `mpc_max_iter` iterations (box-QP iterations only: the interior-point
      stages of a w_e = 0 solve would first pull the plan off its bang-bang bounds); `planning_times`
      records each solve.

    Actions are float64 in physical units, inside both the env's physical and float32 action boxes.
    """

    def __init__(self, env, mode: str = "feedback", options: SolverOptions | None = None, warm_start: bool | None = None,
                 mpc_max_iter: int = 20) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.env = _inner_env(env)
        self.mode = mode
        self.options = options or SolverOptions()
        self.warm_start = (self.env.model.name == "quadcopter") if warm_start is None else warm_start
        self.mpc_max_iter = int(mpc_max_iter)
        flow = self.env.flow if self.env.integrator == "taylor" else None
        self.problem = Problem.from_task(self.env.task, order=self.env.order) if flow is None else Problem(self.env.task, flow)
        space = self.env.action_space
        self._low = np.maximum(self.env._low, space.low.astype(np.float64))
        self._high = np.minimum(self.env._high, space.high.astype(np.float64))
        self.plan: SolveResult | None = None
        self._plan_offset = 0
        self._initial_plans: dict = {}  # (start, target) → plan: the first solve is deterministic
        self.planning_times: list[float] = []

    # --- SB3 interface -------------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """(action, state) as SB3 policies return; a batched observation gets a batched action."""
        obs = np.asarray(observation)
        action = self.act()
        if obs.ndim == 2:
            return action[None, :], state
        return action, state

    # --- acting --------------------------------------------------------------------------
    def act(self) -> np.ndarray:
        """The action for the env's current step, planning when an episode has just started."""
        env = self.env
        k, x = env.k, env.state
        if k == 0 or self.plan is None:
            key = (x.tobytes(), env.x_target.tobytes())
            if key in self._initial_plans:
                self.plan, self._plan_offset = self._initial_plans[key], 0
            else:
                self._replan(x, 0, max_iter=self.options.max_iter, warm=self.warm_start)
                self._initial_plans[key] = self.plan
        elif self.mode == "mpc":
            self._replan(x, k, max_iter=self.mpc_max_iter, warm=False)
        j = k - self._plan_offset
        p = self.plan
        u, tau = p.U[j].copy(), float(p.T[j])
        if self.mode == "feedback":
            u = u + p.K[j, :-1] @ (x - p.X[j])
        a = np.concatenate([u, [tau]])
        return np.minimum(np.maximum(a, self._low), self._high)

    def _replan(self, x: np.ndarray, k: int, max_iter: int, warm: bool) -> None:
        env = self.env
        remaining = env.task.horizon - k
        task = env.task.replace(horizon=remaining, x_start=x, x_target=env.x_target)
        problem = Problem(task, self.problem.flow)
        U0 = T0 = None
        if k > 0 and self.plan is not None:  # shift the previous plan
            j = k - self._plan_offset
            U0, T0 = self.plan.U[j:j + remaining], self.plan.T[j:j + remaining]
        t0 = time.perf_counter()
        barrier = self.options.barrier if k == 0 else "off"
        self.plan = solve(problem, U0=U0, T0=T0, options=self.options, max_iter=max_iter, warm_start=warm and k == 0,
                          barrier=barrier)
        self.planning_times.append(time.perf_counter() - t0)
        self._plan_offset = k
