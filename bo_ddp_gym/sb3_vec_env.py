"""An SB3 `VecEnv` over the native vector env: normalized [-1, 1] actions, SB3's same-step autoreset.

Built by `bo_ddp_gym.wrappers.make_sb3_vec_env` (which adds a `VecMonitor`); importing this module needs
stable-baselines3 (the `rl` extra).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from bo_ddp_gym.envs.vector_env import TimedControlVectorEnv, VectorEnvSlot
from bo_ddp_gym.wrappers import to_normalized, to_physical

INFO_KEYS = ("energy", "time", "distance", "action_clipped")


class SB3VecEnv(VecEnv):
    """SB3's VecEnv API on a TimedControlVectorEnv run with same-step autoreset: a finished env's last
    observation goes to info["terminal_observation"] and its first new one to the returned batch; the
    horizon ends episodes with terminated (never a time-limit truncation). Actions are in [-1, 1] and map
    affinely onto the physical box, exactly as `NormalizedAction` does for one env."""

    def __init__(self, env: TimedControlVectorEnv) -> None:
        if env.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnv needs the vector env in AutoresetMode.SAME_STEP")
        self.env = env
        box = env.single_action_space
        super().__init__(env.num_envs, env.single_observation_space,
                         spaces.Box(-1.0, 1.0, shape=box.shape, dtype=np.float32))
        self.render_mode = env.render_mode
        self._low, self._high = env._low, env._high
        self._actions: np.ndarray | None = None

    def to_physical(self, actions: np.ndarray) -> np.ndarray:
        """[-1, 1] → the physical box, row-wise (the same map as NormalizedAction.action)."""
        return to_physical(actions, self._low, self._high)

    def to_normalized(self, actions: np.ndarray) -> np.ndarray:
        """The physical box → [-1, 1] (NormalizedAction.reverse_action)."""
        return to_normalized(actions, self._low, self._high)

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        obs, info = self.env.reset(seed=seeds, options=options)
        self.reset_infos = [{key: info[key][i] for key in INFO_KEYS} for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self.to_physical(self._actions))
        done = terminated | truncated
        infos: list[dict] = []
        columns = {key: info[key].tolist() for key in INFO_KEYS}
        final = info.get("final_info")
        for i in range(self.num_envs):
            if done[i]:
                d = {key: final[key][i].item() for key in INFO_KEYS}
                d["terminal_observation"] = info["final_obs"][i]
                if "diverged" in final and final["_diverged"][i]:
                    d["diverged"] = True
            else:
                d = {key: columns[key][i] for key in INFO_KEYS}
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos.append(d)
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.env.render()] + [None] * (self.num_envs - 1)

    def render(self, mode: str | None = None):
        return self.env.render()

    # attribute access of the underlying vector env (one object for every index)
    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        method = getattr(self.env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def boddp_slots(self) -> list[VectorEnvSlot]:
        """Env i as a single env for BODDPPolicy, acting in this VecEnv's normalized action space."""
        return [VectorEnvSlot(self.env, i, self.action_space, self.to_normalized) for i in range(self.num_envs)]
