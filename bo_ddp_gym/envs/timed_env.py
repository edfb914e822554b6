"""A Gymnasium environment whose action is [u..., τ]: one step is one interval of the paper's eq. (8)."""
from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np

from bo_ddp_gym.envs import batch
from bo_ddp_gym.envs.layouts import Layouts
from bo_ddp_gym.envs.batch import DIVERGENCE_LIMIT, DIVERGENCE_PENALTY  # noqa: F401  (re-exported)
from bo_ddp_gym.integrators import ExactFlow, RK4Flow, TaylorFlow
from bo_ddp_gym.tasks import Task

INTEGRATORS = ("taylor", "exact", "rk4")


class TaskEnvConfig:
    """The configuration both the single env and the vector env take from their arguments (validated)."""

    def _configure(self, task: Task, order: int, integrator: str, noise, reward_shaping: str | None,
                   randomize_start: bool, render_mode: str | None, randomize_obstacles: bool = False,
                   num_envs: int = 1, plant: dict | None = None) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if plant is not None and not isinstance(plant, dict):
            raise TypeError(f"plant must be a dict of model parameters, got {plant!r}")
        if reward_shaping not in (None, "potential"):
            raise ValueError(f"reward_shaping must be None or 'potential', got {reward_shaping!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.task = task
        self.model = task.model
        self.noise = batch.check_construction(task, noise, randomize_start)
        self.order = order
        self.integrator = integrator
        # the simulated plant: the task's model, or (plant=) the same model class with some parameters changed,
        # while the task (costs, bounds, u_ref) stays the nominal model's: a model mismatch for the planner
        self.plant = dict(plant or {})
        body = type(self.model)(self.model.params, **self.plant) if self.plant else self.model
        self.flow = TaylorFlow(body, order) if integrator == "taylor" else (
            ExactFlow(body) if integrator == "exact" else RK4Flow(body))
        self._planner_flow = self.flow if integrator == "taylor" and not self.plant else None
        self.reward_shaping = reward_shaping
        self.randomize_start = bool(randomize_start)
        if not isinstance(randomize_obstacles, (bool, np.bool_)):
            raise TypeError(f"randomize_obstacles must be True or False, got {randomize_obstacles!r}")
        self.randomize_obstacles = bool(randomize_obstacles)
        # per-env obstacle layouts (bo_ddp_gym.envs.layouts) when randomized, else None: the task's obstacles
        self.layouts = Layouts(task, num_envs) if self.randomize_obstacles else None
        self.render_mode = render_mode
        self._low, self._high, self._slack = batch.action_box(task)

    def reward_signature(self) -> dict:
        """What this env's rewards and transitions depend on besides the state and action, as JSON-able data:
        the system (model class and parameters, the simulated plant's changes), the costs of eq. (9) (w_e,
        w_t, w_f, u_ref, horizon N), the step box (τ_max, τ_min of rule 11), reward shaping, process noise,
        the integrator, and the obstacles and state constraints (a collision ends an episode with a penalty).
        Recorded with demonstrations (planners.rollouts.collect_demonstrations) so that a learner whose
        replay buffer they seed can check that their rewards are those of its own env."""
        def plain(v):
            v = np.asarray(v, dtype=float)
            return v.tolist() if v.ndim else float(v)

        t = self.task
        params = dataclasses.asdict(self.model.params)   # a model's constants are a dataclass (models/base.py)
        return {"model": type(self.model).__name__, "params": {k: plain(v) for k, v in sorted(params.items())},
                "plant": {k: plain(v) for k, v in sorted(self.plant.items())}, "w_e": float(t.w_e),
                "w_t": float(t.w_t), "w_f": float(t.w_f), "u_ref": plain(t.u_ref), "horizon": int(t.horizon),
                "tau_max": float(t.tau_max), "tau_min": float(t.tau_min), "reward_shaping": self.reward_shaping,
                "noise": plain(self.noise), "integrator": self.integrator, "order": int(self.order),
                "obstacles": [repr(o) for o in t.obstacles], "randomize_obstacles": self.randomize_obstacles}

    @property
    def planner_flow(self) -> TaylorFlow:
        """The flow a planner optimizes: the Taylor flow of the task's (nominal) model, whatever the plant."""
        if self._planner_flow is None:
            self._planner_flow = TaylorFlow(self.model, self.order)
        return self._planner_flow

    def _spaces(self):
        dims = None if self.layouts is None else self.layouts.nominal_centers.shape
        return batch.single_spaces(self.task, dims)

    def _episode_layout(self, i: int, options: dict, state: np.ndarray, target: np.ndarray, rng_factory) -> None:
        """Env i's obstacles for a new episode: options["obstacles"], else a draw (randomize_obstacles)."""
        if options.get("obstacles") is not None:
            if self.layouts is None:
                raise ValueError("options['obstacles'] needs randomize_obstacles=True (the observation then carries "
                                 "the layout); for a fixed layout pass obstacles=[...] to the env")
            self.layouts.set(i, options["obstacles"], state, target, self.model)
        elif self.layouts is not None:
            self.layouts.draw(i, rng_factory(), state, target)

    def _layout_features(self, states: np.ndarray, rows=slice(None)):
        return None if self.layouts is None else self.layouts.features(states, rows)


class TimedControlEnv(TaskEnvConfig, gym.Env):
    """Drive `task.model` from `task.x_start` to `task.x_target` in exactly N steps of chosen length.

    Action: float32 Box [u_lower..., 0] … [u_upper..., τ_max], physical units, τ in seconds last.
    Out-of-box actions are clipped (info["action_clipped"]); NaN/inf or wrong shapes raise ValueError;
    τ ≤ τ_min becomes 0 (rule 11), exactly as in the planner.

    Reward: −(w_e·(u−u_ref)ᵀ(u−u_ref)·τ + w_t·τ) per step, and the N-th step adds −w_f·‖x_N − x_target‖²,
    so the undiscounted return is −J of eq. (9). The episode ends with terminated=True after N steps
    (the horizon is part of the task, not a time limit). With task obstacles, a step state inside one
    (‖p − center‖² − r² < −1e-6, the planner's feasibility tolerance) ends the episode at once
    (terminated=True, info["collision"] True; every step of such a task reports it): its reward is
    −(stage cost + w_f·‖x − x_target‖² + COLLISION_PENALTY), COLLISION_PENALTY = 1e4.
    randomize_obstacles=True takes the task's obstacles as the nominal layout and draws one per episode
    (bo_ddp_gym.envs.layouts: centers ±0.3 per coordinate, radii ×[0.75, 1.25], start and target ≥ 0.1
    outside), or reset(options={"obstacles": [...]}) sets it; the observation then ends with per obstacle
    [c − p, r] (its center relative to the vehicle's position, its radius) and `env.obstacles` is the
    episode's layout.

    reward_shaping="potential" adds Φ(x_{k+1}) − Φ(x_k) with Φ(x) = −w_f·‖x − x_target‖² and Φ = 0 at
    the terminal state (Ng et al. 1999, γ = 1): the return becomes −J − Φ(x_0) = −J + w_f·‖x_0 −
    x_target‖², a constant per start, so optimal behaviour is unchanged while every step is informative.

    Observation (float32): [x, x − x_target, steps left / N]. info: float64 "state", cumulative
    "energy" and "time", "distance" to the target, "action_clipped", the applied "u" and "tau".

    plant: model parameters the simulated plant has instead of the task's (e.g. {"mass": 0.515}), the task
    itself (costs, bounds, u_ref) unchanged: a model mismatch for a planner, which plans on the task's model.
    integrator: "taylor" (the TaylorFlow the planner optimizes; default), "exact" (DOP853, the real
    plant) or "rk4". noise σ (scalar or per state) adds σ·sqrt(τ)·ε, ε ~ N(0, I), after each step, drawn
    from the env's seeded generator (a zero-length step adds no noise).
    A non-finite state or one beyond ±1e6 ends the episode (terminated=True, info["diverged"]) with
    reward −1e6 instead of NaN.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, task: Task, order: int = 4, integrator: str = "taylor", noise=0.0,
                 reward_shaping: str | None = None, randomize_start: bool = False,
                 render_mode: str | None = None, randomize_obstacles: bool = False, plant: dict | None = None) -> None:
        self._configure(task, order, integrator, noise, reward_shaping, randomize_start, render_mode,
                        randomize_obstacles, plant=plant)
        self.action_space, self.observation_space = self._spaces()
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
        options = batch.check_reset_options(options)
        super().reset(seed=seed)
        self.state, self.x_target = batch.initial_state(self.task, options, self.randomize_start,
                                                        lambda: self.np_random)
        self._episode_layout(0, options, self.state, self.x_target, lambda: self.np_random)
        if self._renderer is not None:
            self._renderer.obstacles = self.obstacles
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
        a, clipped = batch.check_actions(action, self._low, self._high, self._slack)
        x = self.state
        r = batch.advance(self.task, self.flow, x[None], a, np.array([self.k + 1]), self.x_target[None], self.noise,
                          self._draw, self.reward_shaping, self.layouts)
        u, tau, clipped = r.u[0], float(r.tau[0]), bool(clipped[0])
        self.k += 1
        self.energy += float(r.energy[0])
        self.time += tau
        if r.diverged[0]:
            self._done = True
            info = self._info(clipped, u, tau)
            info["diverged"] = True
            return self._obs(), -DIVERGENCE_PENALTY, True, False, info
        terminated = bool(r.terminated[0])
        self.state = r.states[0]
        self.path.append(self.state.copy())
        self._done = terminated
        if self.render_mode == "human":
            self.render()
        info = self._info(clipped, u, tau)
        if self.task.obstacles:
            info["collision"] = bool(r.collided[0])
        return self._obs(), float(r.reward[0]), terminated, False, info

    def _draw(self, moving: np.ndarray) -> np.ndarray:
        """ε ~ N(0, I) for the process noise, from the env's seeded generator (one draw when it moves)."""
        eps = np.zeros((1, self.task.n))
        if moving[0]:
            eps[0] = self.np_random.standard_normal(self.task.n)
        return eps

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from bo_ddp_gym.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.model, human=self.render_mode == "human", obstacles=self.obstacles)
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

    @property
    def obstacles(self) -> tuple:
        """The current episode's obstacles: the task's, or the episode's draw with randomize_obstacles."""
        return self.task.obstacles if self.layouts is None else self.layouts.obstacles(0)

    def _obs(self) -> np.ndarray:
        return batch.observations(self.state[None], self.x_target[None], np.array([self.k]), self.task.horizon,
                                  self._layout_features(self.state[None]))[0]

    def _info(self, clipped: bool, u, tau) -> dict:
        """u and τ are NaN after a reset (no action applied yet), so every info value keeps one type."""
        return {"state": self.state.copy(), "energy": self.energy, "time": self.time,
                "distance": float(batch.distances(self.state[None], self.x_target[None])[0]),
                "action_clipped": clipped, "step": self.k,
                "u": np.full(self.task.m, np.nan) if u is None else u.copy(), "tau": np.nan if tau is None else tau}

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
