"""Hyperparameters and the SB3 environment stack (normalized actions, Monitor, VecNormalize)."""
from __future__ import annotations

import copy
from pathlib import Path

import yaml

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
ALGOS = ("ppo", "sac", "td3")


def load_hyperparams(env_id: str, algo: str) -> tuple[dict, dict]:
    """(algorithm hyperparameters, env settings) for env_id from hyperparams/<env_id>.yml."""
    path = HYPERPARAMS_DIR / f"{env_id}.yml"
    if not path.exists():
        raise ValueError(f"no hyperparameters for {env_id!r} (looked for {path})")
    data = yaml.safe_load(path.read_text())
    if algo not in data:
        raise ValueError(f"no {algo!r} entry in {path}; entries: {sorted(k for k in data if k != 'env')}")
    return copy.deepcopy(data[algo]), copy.deepcopy(data.get("env", {}))


def make_vec_env(env_id: str, env_kwargs: dict, n_envs: int, seed: int, training: bool, monitor_dir: str | None = None):
    """A VecNormalize(DummyVecEnv) of NormalizedAction+Monitor envs. Evaluation envs (training=False)
    do not update the statistics and report unnormalized rewards."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import bo_ddp_gym  # noqa: F401
    from bo_ddp_gym.wrappers import NormalizedAction

    def factory(rank: int):
        def make():
            env = NormalizedAction(gym.make(env_id, **env_kwargs))
            path = None if monitor_dir is None else str(Path(monitor_dir) / f"monitor_{rank}")
            return Monitor(env, filename=path, info_keywords=("energy", "time", "distance"))
        return make

    venv = DummyVecEnv([factory(i) for i in range(n_envs)])
    venv.seed(seed)
    return VecNormalize(venv, norm_obs=True, norm_reward=training, gamma=1.0, training=training)
