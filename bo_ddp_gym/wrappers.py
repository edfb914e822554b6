"""Wrappers for learning agents: a [-1, 1] action box (what SB3 expects) and an SB3-ready env."""
from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers.utils import rescale_box


def to_physical(actions, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """[-1, 1] → the physical box [low, high] (float64, any leading shape): the map of NormalizedAction."""
    a = np.asarray(actions, dtype=np.float64)
    return low + 0.5 * (a + 1.0) * (high - low)


def to_normalized(actions, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The physical box [low, high] → [-1, 1] (float64, any leading shape): to_physical's inverse."""
    a = np.asarray(actions, dtype=np.float64)
    return 2.0 * (a - low) / (high - low) - 1.0


class NormalizedAction(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Maps actions in [-1, 1]^(m+1) affinely onto the physical box [u_lower, 0] … [u_upper, τ_max].

    Values outside [-1, 1] map outside the physical box and are clipped (and flagged) by the env.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ActionWrapper.__init__(self, env)
        box = env.action_space
        if not isinstance(box, spaces.Box):
            raise TypeError(f"NormalizedAction needs a Box action space, got {box}")
        inner = env.unwrapped
        self._low = getattr(inner, "_low", box.low.astype(np.float64))
        self._high = getattr(inner, "_high", box.high.astype(np.float64))
        self.action_space = spaces.Box(-1.0, 1.0, shape=box.shape, dtype=np.float32)

    def action(self, action):
        return to_physical(action, self._low, self._high)

    def reverse_action(self, action):
        return to_normalized(action, self._low, self._high)


def _inverse_of(wrapper: gym.Wrapper):
    """The map from the actions `wrapper.env` takes to those `wrapper` takes, or None if unknown."""
    if isinstance(wrapper, NormalizedAction):
        return wrapper.reverse_action
    if isinstance(wrapper, gym.wrappers.ClipAction):
        return lambda a: a  # identity on actions inside the inner box, which is all a planner emits
    if isinstance(wrapper, gym.wrappers.RescaleAction):
        kw, box = wrapper._saved_kwargs, wrapper.env.action_space
        bounds = [np.broadcast_to(np.asarray(kw[k], dtype=box.dtype), box.shape).copy() for k in ("min_action", "max_action")]
        _, forward, _ = rescale_box(box, *bounds)
        return lambda a: np.asarray(forward(np.asarray(a, dtype=np.float64)), dtype=np.float64)
    reverse = getattr(wrapper, "reverse_action", None)
    return reverse if callable(reverse) else None


def physical_to_env_action(env: gym.Env) -> Callable[[np.ndarray], np.ndarray]:
    """A function mapping a physical action [u..., τ] of the bo_ddp_gym env at the bottom of `env`'s
    wrapper chain to the action `env` itself takes (normalized behind `NormalizedAction`, rescaled behind
    `RescaleAction`, unchanged behind wrappers that leave the action alone).

    An action wrapper without a known inverse (NormalizedAction, RescaleAction, ClipAction or any wrapper
    with a `reverse_action(action)` method), or any other wrapper that changes the action space, raises
    TypeError naming it: a planner behind it would act in the wrong units without a word.
    """
    inverses = []
    layer = env
    while isinstance(layer, gym.Wrapper):
        inner = layer.env
        if isinstance(layer, gym.ActionWrapper) or layer.action_space != inner.action_space:
            inverse = _inverse_of(layer)
            if inverse is None:
                raise TypeError(f"cannot map planned actions through {type(layer).__name__}: it transforms actions "
                                "and has no known inverse (give it a reverse_action(action) method, or plan on the "
                                "env below it)")
            inverses.append(inverse)
        layer = inner
    inverses.reverse()  # innermost first

    def to_env(action: np.ndarray) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        for inverse in inverses:
            a = np.asarray(inverse(a), dtype=np.float64)
        return a

    return to_env


def make_sb3_env(env_id: str, monitor_file: str | None = None, **kwargs) -> gym.Env:
    """gym.make(env_id, **kwargs) with normalized actions inside an SB3 Monitor (episode returns logged)."""
    from stable_baselines3.common.monitor import Monitor

    return Monitor(NormalizedAction(gym.make(env_id, **kwargs)), filename=monitor_file,
                   info_keywords=("energy", "time", "distance"))


def make_sb3_vec_env(env_id: str, n_envs: int, monitor_file: str | None = None, seed: int | None = None, **kwargs):
    """An SB3 VecEnv of `n_envs` copies of env_id stepped together by the native vector env (one compiled
    flow call per step), with normalized [-1, 1] actions and a VecMonitor (episode return, length and
    energy/time/distance logged to `monitor_file`). `seed` seeds env i with seed + i at the first reset."""
    from stable_baselines3.common.vec_env import VecMonitor

    from bo_ddp_gym.sb3_vec_env import SB3VecEnv

    native = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                          autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **kwargs)
    venv = SB3VecEnv(native)
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv, filename=monitor_file, info_keywords=("energy", "time", "distance"))
