"""Load a run directory (trained or cloned) and evaluate it on the unshaped env: returns are −J."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np


class SB3Agent:
    """A saved SB3 model with its frozen VecNormalize statistics, acting on raw env observations in the
    physical action box (so `planners.rollouts.rollout` can drive it like BODDPPolicy)."""

    def __init__(self, run_dir: str | Path) -> None:
        import pickle

        import torch

        from planners.rl.train import algo_class

        torch.set_num_threads(1)
        run_dir = Path(run_dir)
        self.config = json.loads((run_dir / "config.json").read_text())
        algo = self.config.get("policy_algo", self.config["algo"])
        self.model = algo_class(algo).load(run_dir / "model.zip", device="cpu")
        with open(run_dir / "vecnormalize.pkl", "rb") as fh:
            self.vecnorm = pickle.load(fh)
        self.vecnorm.training = False

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = self.vecnorm.normalize_obs(np.asarray(observation, dtype=np.float64)[None])
        action, _ = self.model.predict(obs.astype(np.float32), deterministic=deterministic)
        return np.clip(action[0], -1.0, 1.0), state


def evaluate_run(run_dir: str | Path, episodes: int = 10, seed: int = 20_000, randomize_start: bool = False,
                 tol: float = 0.1, env_overrides: dict | None = None) -> dict:
    """Mean/std of return, energy, time, terminal error, success rate and inference time per step.

    env_overrides change the evaluation env, e.g. {"integrator": "exact"} or {"noise": 0.05} to test
    the agent on a plant other than the one it was trained on."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from bo_ddp_gym.wrappers import NormalizedAction
    from planners.rollouts import rollout

    agent = SB3Agent(run_dir)
    kwargs = dict(agent.config.get("eval_env_kwargs", {})) | dict(env_overrides or {})
    env = NormalizedAction(gym.make(agent.config["env_id"], **kwargs))
    trajs = []
    t0 = time.perf_counter()
    for i in range(episodes):
        trajs.append(rollout(env, agent, seed=seed + i, options={"randomize_start": randomize_start}))
    wall = time.perf_counter() - t0
    return summarize(trajs, tol) | {"eval_wall_s": wall}


def null_episode_cost(env_id: str, env_kwargs: dict | None = None, seed: int = 50_000) -> float:
    """J (= −return) of the episode that never moves: every step's duration τ = 0 (the controls at the
    middle of their box, which a zero-length step does not apply), so the running cost of eq. (9) is 0 and
    J = w_f·‖x₀ − x_target‖² of the start that reset(seed) gives. The cost a learner reaches by shrinking
    every step to nothing instead of flying: a trained policy whose J sits at it has learned to stay put.
    Shaping is switched off (the return is −J)."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    env = gym.make(env_id, **{**(env_kwargs or {}), "reward_shaping": None}).unwrapped
    env.reset(seed=seed)
    action = 0.5 * (env._low + env._high)
    action[-1] = 0.0
    total, done = 0.0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(action)
        total += reward
        done = terminated or truncated
    return -float(total)


def summarize(trajs: list, tol: float = 0.1) -> dict:
    """Mean/std of return, J's median and interquartile mean (J = −return), energy, time, terminal error,
    success rate (terminal error < tol) and inference time per step over the episodes."""
    steps = sum(t.length for t in trajs)
    return summary_of([t.episode_return for t in trajs], [t.terminal_error for t in trajs],
                      1000 * sum(t.inference_time_s for t in trajs) / steps, tol,
                      energies=[t.energy for t in trajs], times=[t.time for t in trajs])


def summary_of(returns, terminal_errors, inference_ms_per_step: float, tol: float = 0.1, energies=None,
               times=None) -> dict:
    """`summarize`'s record from per-episode returns and terminal errors (energy and time NaN when not
    given): for evaluations that were stored without their trajectories."""
    from planners.rl.stats import iqm

    R, E = np.asarray(returns, dtype=float), np.asarray(terminal_errors, dtype=float)
    return {"return_mean": float(R.mean()), "return_std": float(R.std()), "returns": R.tolist(),
            "J_median": float(np.median(-R)), "J_iqm": iqm(-R),
            "energy_mean": float(np.mean(energies)) if energies is not None else math.nan,
            "time_mean": float(np.mean(times)) if times is not None else math.nan,
            "terminal_error_mean": float(E.mean()), "terminal_error_std": float(E.std()), "terminal_errors": E.tolist(),
            "success_rate": float(np.mean(E < tol)), "inference_ms_per_step": float(inference_ms_per_step),
            "episodes": len(R)}
