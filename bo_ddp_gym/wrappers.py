"""Wrappers for learning agents: a [-1, 1] action box (what SB3 expects) and an SB3-ready env."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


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
        a = np.asarray(action, dtype=np.float64)
        return self._low + 0.5 * (a + 1.0) * (self._high - self._low)

    def reverse_action(self, action):
        a = np.asarray(action, dtype=np.float64)
        return (2.0 * (a - self._low) / (self._high - self._low) - 1.0).astype(np.float32)


def make_sb3_env(env_id: str, monitor_file: str | None = None, **kwargs) -> gym.Env:
    """gym.make(env_id, **kwargs) with normalized actions inside an SB3 Monitor (episode returns logged)."""
    from stable_baselines3.common.monitor import Monitor

    return Monitor(NormalizedAction(gym.make(env_id, **kwargs)), filename=monitor_file,
                   info_keywords=("energy", "time", "distance"))
