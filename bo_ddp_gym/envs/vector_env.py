"""A native vector environment: K copies of a TimedControlEnv advanced by one compiled flow call per step.

    envs = gym.make_vec("BODDP-Car-v0", num_envs=1024, vectorization_mode="vector_entry_point", noise=0.01)

Semantics are those of K single envs in a `SyncVectorEnv` (tests/test_vector_env.py steps both side by
side): the same observations, rewards, flags and `info` values, seeding env i with seed + i, and the
Gymnasium 1.x next-step autoreset (an env that ended is reset by the following `step`, whose action for
it is ignored; its reward is 0). `autoreset_mode=AutoresetMode.SAME_STEP` resets in the same step and
reports `final_obs`/`final_info` instead (what SB3's VecEnv API expects; `make_sb3_vec_env` uses it).
The step itself (`batch.advance`) has no Python loop over envs; process noise draws one vector per
moving env from that env's own generator, and resets loop over the envs being reset.

info holds stacked arrays: "state" (K, n), "energy", "time", "distance", "tau", "step" (K,),
"action_clipped" (K,) bool, "u" (K, m) (u and τ are NaN for envs just reset), "diverged" with its mask
"_diverged" True only where an env diverged; every other key's "_key" mask is all True.
integrator "taylor" steps the batch in C; "exact" and "rk4" step it with their own (looped / vectorized
numpy) code. render_mode="rgb_array" renders env 0.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from bo_ddp_gym.envs import batch
from bo_ddp_gym.envs.systems import build_task, resolve_task
from bo_ddp_gym.envs.timed_env import TaskEnvConfig
from bo_ddp_gym.tasks import CAR_OBSTACLES, QUADCOPTER_OBSTACLES, Task, car_task, cartpole_task, quadcopter_task


class TimedControlVectorEnv(TaskEnvConfig, VectorEnv):
    """K envs of one task, stepped together. Arguments as TimedControlEnv, plus num_envs and autoreset_mode."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task: Task, num_envs: int, order: int = 4, integrator: str = "taylor", noise=0.0,
                 reward_shaping: str | None = None, randomize_start: bool = False, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, randomize_obstacles: bool = False,
                 plant: dict | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.autoreset_mode = mode
        self.num_envs = int(num_envs)
        self._configure(task, order, integrator, noise, reward_shaping, randomize_start, render_mode,
                        randomize_obstacles, self.num_envs, plant)
        self.single_action_space, self.single_observation_space = self._spaces()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        K = self.num_envs
        self.states = np.tile(task.x_start, (K, 1))
        self.targets = np.tile(task.x_target, (K, 1))
        self.k = np.zeros(K, dtype=np.int64)
        self.energy = np.zeros(K)
        self.time = np.zeros(K)
        self._rngs: list[np.random.Generator | None] = [None] * K
        self._autoreset = np.zeros(K, dtype=bool)
        self._started = False
        self._path0: list[np.ndarray] = []
        self._renderer = None

    # --- Gymnasium vector API ------------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict[str, Any] | None = None):
        """Reset every env (or those in options["reset_mask"]); seed s seeds env i with s + i, like
        SyncVectorEnv; the other options apply to every env reset, as in the single env."""
        K = self.num_envs
        if seed is None:
            seeds = [None] * K
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(K)]
        else:
            seeds = list(seed)
            if len(seeds) != K:
                raise ValueError(f"seed must be None, an int or a list of num_envs={K} seeds, got {len(seeds)} seeds")
        options = dict(options or {}) if isinstance(options, dict) or options is None else options
        mask = np.ones(K, dtype=bool)
        if isinstance(options, dict) and "reset_mask" in options:
            mask = np.asarray(options.pop("reset_mask"))
            if mask.shape != (K,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({K},) with a True, got {mask!r}")
        options = batch.check_reset_options(options)
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self._reset_envs(mask, options)
        self._autoreset[mask] = False
        self._started = True
        info = self._infos(mask, np.zeros(K, dtype=bool), np.zeros(K, dtype=bool), reset=mask)
        return self._observations(), info

    def step(self, actions):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        K = self.num_envs
        a, clipped = batch.check_actions(actions, self._low, self._high, self._slack, num_envs=K)
        resetting = self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(K, bool)
        live = ~resetting
        r = batch.advance(self.task, self.flow, self.states, a, self.k + 1, self.targets, self.noise,
                          self._draw_for(live), self.reward_shaping, self.layouts)
        reward = np.where(live, r.reward, 0.0)
        terminated = live & r.terminated
        self.states = np.where(live[:, None], r.states, self.states)
        self.k = np.where(live, self.k + 1, self.k)
        self.energy = np.where(live, self.energy + r.energy, self.energy)
        self.time = np.where(live, self.time + r.tau, self.time)
        clipped &= live
        u = np.where(live[:, None], r.u, np.nan)
        tau = np.where(live, r.tau, np.nan)
        diverged = live & r.diverged
        collided = live & r.collided
        if live[0] and not diverged[0] and self.render_mode is not None:
            self._path0.append(self.states[0].copy())
        final = None
        if resetting.any():
            self._reset_envs(resetting, {})
        if self.autoreset_mode == AutoresetMode.SAME_STEP and terminated.any():
            final = (self._observations()[terminated], self._infos(np.ones(K, bool), clipped, diverged, u=u, tau=tau,
                                                                    only=terminated, collided=collided))
            self._reset_envs(terminated, {})
            u, tau = np.where(terminated[:, None], np.nan, u), np.where(terminated, np.nan, tau)
            clipped = clipped & ~terminated
        same_step = final is not None  # the ended envs were reset: their info is the reset info
        info = self._infos(np.ones(K, bool), clipped, diverged & ~terminated if same_step else diverged, u=u, tau=tau,
                           reset=resetting | terminated if same_step else resetting, collided=collided)
        if final is not None:
            obs_final = np.full(K, None, dtype=object)
            for j, i in enumerate(np.flatnonzero(terminated)):
                obs_final[i] = final[0][j]
            info["final_obs"], info["_final_obs"] = obs_final, terminated.copy()
            info["final_info"], info["_final_info"] = final[1], terminated.copy()
        self._autoreset = terminated.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(K, bool)
        return self._observations(), reward, terminated, np.zeros(K, dtype=bool), info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from bo_ddp_gym.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.model, human=False, obstacles=self.task.obstacles)
        if self.layouts is not None:
            self._renderer.obstacles = self.layouts.obstacles(0)
        return self._renderer.draw(np.array(self._path0 or [self.states[0]]), self.targets[0], int(self.k[0]),
                                   self.task.horizon, float(self.time[0]))

    def boddp_slots(self) -> list[VectorEnvSlot]:
        """Every env as a single env for BODDPPolicy (physical actions)."""
        return [VectorEnvSlot(self, i) for i in range(self.num_envs)]

    def close_extras(self, **kwargs) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- helpers --------------------------------------------------------------------------------
    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(None)
        return self._rngs[i]

    def _draw_for(self, live: np.ndarray):
        """ε for the moving envs among `live`, each from its own generator (the order SyncVectorEnv draws in)."""
        def draw(moving: np.ndarray) -> np.ndarray:
            eps = np.zeros((self.num_envs, self.task.n))
            for i in np.flatnonzero(moving & live):
                eps[i] = self._rng(i).standard_normal(self.task.n)
            return eps
        return draw

    def _reset_envs(self, mask: np.ndarray, options: dict) -> None:
        for i in np.flatnonzero(mask):
            self.states[i], self.targets[i] = batch.initial_state(self.task, options, self.randomize_start,
                                                                  lambda i=i: self._rng(i))
            self._episode_layout(i, options, self.states[i], self.targets[i], lambda i=i: self._rng(i))
        self.k[mask] = 0
        self.energy[mask] = 0.0
        self.time[mask] = 0.0
        if mask[0]:
            self._path0 = [self.states[0].copy()]

    def _observations(self) -> np.ndarray:
        return batch.observations(self.states, self.targets, self.k, self.task.horizon, self._layout_features(self.states))

    def _infos(self, present: np.ndarray, clipped: np.ndarray, diverged: np.ndarray, u=None, tau=None,
               reset=None, only=None, collided=None) -> dict:
        """The vector info dict (stacked arrays with `_key` masks); `only` restricts to the envs that ended
        (final_info of SAME_STEP autoreset). u, τ default to NaN (envs just reset)."""
        K, m = self.num_envs, self.task.m
        u = np.full((K, m), np.nan) if u is None else u
        tau = np.full(K, np.nan) if tau is None else tau
        if reset is not None:
            u, tau = np.where(np.asarray(reset)[:, None], np.nan, u), np.where(reset, np.nan, tau)
            clipped = clipped & ~np.asarray(reset)
        rows = present if only is None else only
        info = {"state": self.states.copy(), "energy": self.energy.copy(), "time": self.time.copy(),
                "distance": batch.distances(self.states, self.targets), "action_clipped": clipped.copy(),
                "step": self.k.copy(), "u": u.copy(), "tau": tau.copy()}
        for key in list(info):
            info[f"_{key}"] = rows.copy()
        if diverged.any():
            info["diverged"], info["_diverged"] = diverged.copy(), diverged.copy()
        if self.task.obstacles:
            collided = (np.zeros(K, bool) if collided is None else collided) & rows
            if reset is not None:
                collided = collided & ~np.asarray(reset)
            info["collision"], info["_collision"] = collided.copy(), rows.copy()
        return info


class VectorEnvSlot:
    """Env i of a TimedControlVectorEnv seen as one env (what BODDPPolicy reads): its task and flow, its
    float64 state, step index and target, its observation row, and the action space it is driven in
    (`to_env_action` maps a physical action into it)."""

    def __init__(self, vec: TimedControlVectorEnv, index: int, action_space=None, to_env_action=None) -> None:
        self.vec, self.index = vec, index
        self.task, self.model, self.flow = vec.task, vec.model, vec.flow
        self.order, self.integrator = vec.order, vec.integrator
        self._low, self._high = vec._low, vec._high
        self.action_space = vec.single_action_space if action_space is None else action_space
        self.to_env_action = to_env_action or (lambda a: np.asarray(a, dtype=np.float64))

    @property
    def unwrapped(self) -> "VectorEnvSlot":
        return self

    @property
    def state(self) -> np.ndarray:
        return self.vec.states[self.index]

    @property
    def k(self) -> int:
        return int(self.vec.k[self.index])

    @property
    def x_target(self) -> np.ndarray:
        return self.vec.targets[self.index]

    @property
    def planner_flow(self):
        return self.vec.planner_flow

    @property
    def obstacles(self) -> tuple:
        """Env i's current obstacles (its episode's draw with randomize_obstacles)."""
        return self.task.obstacles if self.vec.layouts is None else self.vec.layouts.obstacles(self.index)

    @property
    def layouts(self):
        return self.vec.layouts

    def _obs(self) -> np.ndarray:
        i = self.index
        return batch.observations(self.vec.states[i:i + 1], self.vec.targets[i:i + 1], self.vec.k[i:i + 1],
                                  self.task.horizon, self.vec._layout_features(self.vec.states[i:i + 1], slice(i, i + 1)))[0]


class _SystemVectorEnv(TimedControlVectorEnv):
    task_factory = staticmethod(car_task)
    default_ratio = 1.0
    default_obstacles: tuple | None = None

    def __init__(self, num_envs: int = 1, *, w_e=None, w_t=None, w_f=None, w_t_over_w_e=None, horizon=None,
                 start=None, target=None, tau_max=None, tau_min=None, model=None, order: int = 4,
                 integrator: str = "taylor", noise=0.0, reward_shaping=None, randomize_start: bool = False,
                 render_mode=None, autoreset_mode=AutoresetMode.NEXT_STEP, obstacles=None,
                 randomize_obstacles: bool = False, plant: dict | None = None) -> None:
        task = build_task(type(self).task_factory, self.default_ratio, w_e=w_e, w_t=w_t, w_f=w_f,
                          w_t_over_w_e=w_t_over_w_e, horizon=horizon, start=start, target=target,
                          tau_max=tau_max, tau_min=tau_min, model=model,
                          obstacles=self.default_obstacles if obstacles is None else obstacles)
        super().__init__(task, num_envs, order=order, integrator=integrator, noise=noise,
                         reward_shaping=reward_shaping, randomize_start=randomize_start, render_mode=render_mode,
                         autoreset_mode=autoreset_mode, randomize_obstacles=randomize_obstacles, plant=plant)


class CarVectorEnv(_SystemVectorEnv):
    """BODDP-Car-v0 as a native vector env (see CarEnv)."""


class QuadcopterVectorEnv(_SystemVectorEnv):
    """BODDP-Quadcopter-v0 as a native vector env (see QuadcopterEnv)."""

    task_factory = staticmethod(quadcopter_task)
    default_ratio = 199.0


class CarObstaclesVectorEnv(CarVectorEnv):
    """BODDP-CarObstacles-v0 as a native vector env (see CarObstaclesEnv)."""

    default_obstacles = CAR_OBSTACLES


class QuadcopterObstaclesVectorEnv(QuadcopterVectorEnv):
    """BODDP-QuadcopterObstacles-v0 as a native vector env (see QuadcopterObstaclesEnv)."""

    default_obstacles = QUADCOPTER_OBSTACLES


class CartPoleVectorEnv(_SystemVectorEnv):
    """BODDP-CartPole-v0 as a native vector env (see CartPoleEnv)."""

    task_factory = staticmethod(cartpole_task)
    default_ratio = 1.0


class TaskVectorEnv(TimedControlVectorEnv):
    """BODDP-Task-v0 as a native vector env (see TaskEnv)."""

    def __init__(self, num_envs: int = 1, task: Task | None = None, *, model=None, order: int = 4,
                 integrator: str = "taylor", noise=0.0, reward_shaping=None, randomize_start: bool = False,
                 render_mode=None, autoreset_mode=AutoresetMode.NEXT_STEP, randomize_obstacles: bool = False,
                 plant: dict | None = None, **task_fields) -> None:
        super().__init__(resolve_task(task, model, task_fields), num_envs, order=order, integrator=integrator,
                         noise=noise, reward_shaping=reward_shaping, randomize_start=randomize_start,
                         render_mode=render_mode, autoreset_mode=autoreset_mode,
                         randomize_obstacles=randomize_obstacles, plant=plant)
