"""A Gymnasium environment whose action is [u..., τ]: one step is one interval of the paper's eq. (8)."""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bo_ddp_gym.integrators import ExactFlow, RK4Flow, TaylorFlow
from bo_ddp_gym.tasks import Task

INTEGRATORS = ("taylor", "exact", "rk4")
DIVERGENCE_PENALTY = 1e6
DIVERGENCE_LIMIT = 1e6


def _check_magnitude(name: str, x: np.ndarray) -> None:
    """States beyond the divergence limit end an episode at once (and overflow the float32 observation)."""
    big = np.abs(x) > DIVERGENCE_LIMIT
    if np.any(big):
        i = int(np.argmax(big))
        raise ValueError(f"{name} must lie within ±{DIVERGENCE_LIMIT:g} (the divergence limit), got {name}[{i}] = {x[i]:g}")


class TimedControlEnv(gym.Env):
    """Drive `task.model` from `task.x_start` to `task.x_target` in exactly N steps of chosen length.

    Action: float32 Box [u_lower..., 0] … [u_upper..., τ_max], physical units, τ in seconds last.
    Out-of-box actions are clipped (info["action_clipped"]); NaN/inf or wrong shapes raise ValueError;
    τ ≤ τ_min becomes 0 (rule 11), exactly as in the planner.

    Reward: −(w_e·(u−u_ref)ᵀ(u−u_ref)·τ + w_t·τ) per step, and the N-th step adds −w_f·‖x_N − x_target‖²,
    so the undiscounted return is −J of eq. (9). The episode ends with terminated=True after N steps
    (the horizon is part of the task, not a time limit).

    reward_shaping="potential" adds Φ(x_{k+1}) − Φ(x_k) with Φ(x) = −w_f·‖x − x_target‖² and Φ = 0 at
    the terminal state (Ng et al. 1999, γ = 1): the return becomes −J − Φ(x_0) = −J + w_f·‖x_0 −
    x_target‖², a constant per start, so optimal behaviour is unchanged while every step is informative.

    Observation (float32): [x, x − x_target, steps left / N]. info: float64 "state", cumulative
    "energy" and "time", "distance" to the target, "action_clipped", the applied "u" and "tau".

    integrator: "taylor" (the TaylorFlow the planner optimizes; default), "exact" (DOP853, the real
    plant) or "rk4". noise σ (scalar or per state) adds σ·sqrt(τ)·ε, ε ~ N(0, I), after each step, drawn
    from the env's seeded generator (a zero-length step adds no noise).
    A non-finite state or one beyond ±1e6 ends the episode (terminated=True, info["diverged"]) with
    reward −1e6 instead of NaN.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, task: Task, order: int = 4, integrator: str = "taylor", noise=0.0,
                 reward_shaping: str | None = None, randomize_start: bool = False,
                 render_mode: str | None = None) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if reward_shaping not in (None, "potential"):
            raise ValueError(f"reward_shaping must be None or 'potential', got {reward_shaping!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.task = task
        self.model = task.model
        n, m = task.n, task.m
        sigma = np.asarray(noise)
        if sigma.dtype.kind not in "fiu":
            raise TypeError(f"noise must be a real number or array, got {noise!r}")
        if sigma.ndim > 1 or (sigma.ndim == 1 and sigma.shape != (n,)):
            raise ValueError(f"noise must be a scalar or have shape ({n},) (one sigma per state), got shape {sigma.shape}")
        self.noise = np.broadcast_to(sigma.astype(np.float64), (n,)).copy()
        if not np.all(np.isfinite(self.noise)) or np.any(self.noise < 0):
            raise ValueError(f"noise must be finite and >= 0, got {noise!r}")
        if not isinstance(randomize_start, (bool, np.bool_)):
            raise TypeError(f"randomize_start must be True or False, got {randomize_start!r}")
        for name, x in (("start", task.x_start), ("target", task.x_target)):
            _check_magnitude(name, x)
        self.order = order
        self.integrator = integrator
        self.flow = TaylorFlow(self.model, order) if integrator == "taylor" else (
            ExactFlow(self.model) if integrator == "exact" else RK4Flow(self.model))
        self.reward_shaping = reward_shaping
        self.randomize_start = bool(randomize_start)
        self.render_mode = render_mode
        self._low = np.concatenate([task.u_lower, [0.0]])
        self._high = np.concatenate([task.u_upper, [task.tau_max]])
        self._slack = 1e-6 * np.maximum(1.0, np.abs(self._high))  # float32 rounding of the bounds
        self.action_space = spaces.Box(self._low.astype(np.float32), self._high.astype(np.float32), dtype=np.float32)
        obs_high = np.concatenate([np.full(2 * n, np.inf), [1.0]]).astype(np.float32)
        obs_low = np.concatenate([np.full(2 * n, -np.inf), [0.0]]).astype(np.float32)
        self.observation_space = spaces.Box(obs_low, obs_high, dtype=np.float32)
        self.x_target = task.x_target.copy()
        self.state = task.x_start.copy()
        self.k = 0
        self.energy = 0.0
        self.time = 0.0
        self._done = True
        self.path: list[np.ndarray] = []
        self._renderer = None

    # --- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}: {options!r}")
        if "randomize_start" in (options or {}) and not isinstance(options["randomize_start"], (bool, np.bool_)):
            raise TypeError(f"options['randomize_start'] must be True or False, got {options['randomize_start']!r}")
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"state", "target", "randomize_start"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: ['randomize_start', 'state', 'target']")
        n = self.task.n
        self.x_target = self._state_option("target", options.get("target"), self.task.x_target)
        if options.get("state") is not None:
            self.state = self._state_option("state", options["state"], self.task.x_start)
        elif options.get("randomize_start", self.randomize_start):
            spread = self.task.start_spread
            self.state = self.task.x_start + self.np_random.uniform(-spread, spread, n)
        else:
            self.state = self.task.x_start.copy()
        self.k = 0
        self._done = False
        self.energy = 0.0
        self.time = 0.0
        self.path = [self.state.copy()]
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._info(clipped=False, u=None, tau=None)

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        raw = np.asarray(action)
        if raw.dtype.kind not in "fiu":
            raise TypeError(f"action must be an array of real numbers, got dtype {raw.dtype}: {action!r}")
        a = raw.astype(np.float64)
        if a.shape != self._low.shape:
            raise ValueError(f"action must have shape {self._low.shape} ([u..., tau]), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a}")
        clipped = bool(np.any(a < self._low - self._slack) or np.any(a > self._high + self._slack))
        a = np.minimum(np.maximum(a, self._low), self._high)
        u = a[:-1]
        tau = float(self.task.apply_tau_rule(a[-1]))
        x = self.state
        x_next = self.flow._step_checked(x[None], u[None], np.array([tau]))[0]
        if tau > 0 and np.any(self.noise > 0):
            x_next = x_next + self.noise * math.sqrt(tau) * self.np_random.standard_normal(self.task.n)
        self.k += 1
        stage = float(self.task.stage_cost(u, tau))
        self.energy += float(self.task.energy(u, tau))
        self.time += tau
        if not np.all(np.isfinite(x_next)) or np.max(np.abs(x_next)) > DIVERGENCE_LIMIT:
            self._done = True
            info = self._info(clipped, u, tau)
            info["diverged"] = True
            return self._obs(), -DIVERGENCE_PENALTY, True, False, info
        reward = -stage
        terminated = self.k >= self.task.horizon
        if terminated:
            reward -= float(self.terminal_cost(x_next))
        if self.reward_shaping == "potential":
            phi_next = 0.0 if terminated else -float(self.terminal_cost(x_next))
            reward += phi_next + float(self.terminal_cost(x))
        self.state = x_next
        self.path.append(x_next.copy())
        self._done = terminated
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, False, self._info(clipped, u, tau)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from bo_ddp_gym.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.model, human=self.render_mode == "human")
        frame = self._renderer.draw(np.array(self.path), self.x_target, self.k, self.task.horizon, self.time)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- helpers ---------------------------------------------------------------------------
    def terminal_cost(self, x) -> float:
        """w_f·‖x − target‖² for the current episode's target."""
        d = np.asarray(x) - self.x_target
        return self.task.w_f * float(d @ d)

    def _state_option(self, name: str, value, default: np.ndarray) -> np.ndarray:
        if value is None:
            return default.copy()
        arr = np.array(value, dtype=np.float64)
        if arr.shape != (self.task.n,):
            raise ValueError(f"options['{name}'] must have shape ({self.task.n},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"options['{name}'] must be finite, got {arr}")
        _check_magnitude(f"options['{name}']", arr)
        return arr

    def _obs(self) -> np.ndarray:
        left = (self.task.horizon - self.k) / self.task.horizon
        return np.concatenate([self.state, self.state - self.x_target, [left]]).astype(np.float32)

    def _info(self, clipped: bool, u, tau) -> dict:
        d = self.state - self.x_target
        return {"state": self.state.copy(), "energy": self.energy, "time": self.time,
                "distance": float(np.sqrt(d @ d)), "action_clipped": clipped, "step": self.k,
                "u": None if u is None else u.copy(), "tau": tau}

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
