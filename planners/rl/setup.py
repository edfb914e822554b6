"""Hyperparameters and the SB3 environment stack (native vector env, normalized actions, VecMonitor, VecNormalize)."""
from __future__ import annotations

import copy
from pathlib import Path

import yaml

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
ALGOS = ("ppo", "sac", "td3")   # stable-baselines3 (PyTorch): every path, rl-zoo3 conf files, BC and DAgger policies
# The same algorithms in JAX (sbx, by the SB3 maintainers; optional extra `sbx`): faster per core for the
# off-policy learners (benchmarks/rl_throughput.py, results/rl_throughput). Trained, resumed and evaluated like
# the others; BC clones their actors too (planners.rl.bc_jax), so init_from seeds them from a BC run of their own.
JAX_ALGOS = ("sbx-sac", "sbx-td3", "sbx-tqc")
TRAINABLE = ALGOS + JAX_ALGOS


def load_hyperparams(env_id: str, algo: str) -> tuple[dict, dict]:
    """(algorithm hyperparameters, env settings) for env_id from hyperparams/<env_id>.yml: the file's `env`
    section, overridden by the algorithm entry's own `env_kwargs` (as rl-zoo3 spells it)."""
    path = HYPERPARAMS_DIR / f"{env_id}.yml"
    if not path.exists():
        raise ValueError(f"no hyperparameters for {env_id!r} (looked for {path})")
    data = yaml.safe_load(path.read_text())
    if algo not in data:
        raise ValueError(f"no {algo!r} entry in {path}; entries: {sorted(k for k in data if k != 'env')}")
    hp = copy.deepcopy(data[algo])
    env = {**copy.deepcopy(data.get("env", {})), **hp.pop("env_kwargs", {})}
    return hp, env


def schedule(value):
    """A learning rate (or clip range) from the YAML: a number, or "lin_<v>" (rl-zoo3's notation) for a
    linear decay from v to 0 over training."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return value


try:   # the `rl` extra; without it the module still imports (its functions import SB3 when called)
    from stable_baselines3.common.running_mean_std import RunningMeanStd as _RunningMeanStd
except ImportError:  # pragma: no cover
    _RunningMeanStd = object


class FrozenRunningMeanStd(_RunningMeanStd):
    """VecNormalize statistics that ignore updates (see frozen_statistics); pickled with vecnormalize.pkl."""

    def update(self, arr) -> None:
        return None


def frozen_statistics(rms) -> FrozenRunningMeanStd:
    """A copy of a VecNormalize RunningMeanStd whose update() does nothing: the observation statistics of a
    policy seeded by behaviour cloning stay those it was fitted with. Why: SB3's VecNormalize keeps
    updating them from training's own states, and a cloned network fed differently normalized inputs is no
    longer the clone (measured: the car's BC actor, J = 7.84 from the paper's start, at J = 8014 with its
    weights untouched after 20k SAC steps' worth of statistics, the first 5000 of them random actions)."""
    frozen = FrozenRunningMeanStd(shape=rms.mean.shape)
    frozen.mean, frozen.var, frozen.count = rms.mean.copy(), rms.var.copy(), rms.count
    return frozen


def make_vec_env(env_id: str, env_kwargs: dict, n_envs: int, seed: int, training: bool, monitor_dir: str | None = None,
                 normalize: dict | None = None, gamma: float = 1.0):
    """VecNormalize over the native vector env (`bo_ddp_gym.wrappers.make_sb3_vec_env`: n_envs copies
    stepped by one compiled call, normalized [-1, 1] actions, a VecMonitor writing monitor.monitor.csv into
    monitor_dir). Evaluation envs (training=False) do not update the statistics and report unnormalized
    rewards. `normalize` passes VecNormalize options (clip_reward, clip_obs, and gamma, which overrides
    `gamma`). `gamma`: the discount of the running return whose standard deviation scales the rewards, the
    learner's own γ (as rl-zoo3 sets it; train() passes it), so a discounted learner sees rewards scaled by
    its discounted return's spread."""
    from stable_baselines3.common.vec_env import VecNormalize

    import bo_ddp_gym  # noqa: F401
    from bo_ddp_gym.wrappers import make_sb3_vec_env

    monitor = None if monitor_dir is None else str(Path(monitor_dir) / "monitor")
    venv = make_sb3_vec_env(env_id, n_envs, monitor_file=monitor, seed=seed, **env_kwargs)
    options = {"gamma": gamma, **(normalize or {})}
    return VecNormalize(venv, norm_obs=True, norm_reward=training, training=training, **options)
