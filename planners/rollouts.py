"""Roll a policy (BO-DDP or any SB3 model) through an env, and collect demonstration datasets."""
from __future__ import annotations

import dataclasses
import json
import sys
import time

import numpy as np

from bo_ddp_gym.wrappers import to_normalized


@dataclasses.dataclass
class Trajectory:
    """One episode: states (N+1, n) float64, observations (N+1, d), actions (N, m+1), rewards (N,), infos."""

    states: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    infos: list
    episode_return: float
    energy: float
    time: float
    terminal_error: float
    inference_time_s: float

    @property
    def length(self) -> int:
        return len(self.rewards)


def rollout(env, policy, seed: int | None = None, options: dict | None = None, render: bool = False) -> Trajectory:
    """Run one episode; `policy.predict(obs, deterministic=True)` picks actions (SB3 models and BODDPPolicy)."""
    obs, info = env.reset(seed=seed, options=options)
    states, observations, actions, rewards, infos, frames = [info["state"]], [obs], [], [], [], []
    spent = 0.0
    done = False
    while not done:
        t0 = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        spent += time.perf_counter() - t0
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        states.append(info["state"])
        observations.append(obs)
        actions.append(np.asarray(action, dtype=np.float64))
        rewards.append(float(reward))
        infos.append(info)
        if render:
            frames.append(env.render())
    traj = Trajectory(states=np.array(states), observations=np.array(observations), actions=np.array(actions),
                      rewards=np.array(rewards), infos=infos, episode_return=float(np.sum(rewards)),
                      energy=float(info["energy"]), time=float(info["time"]), terminal_error=float(info["distance"]),
                      inference_time_s=spent)
    if render:
        traj.frames = frames  # type: ignore[attr-defined]
    return traj


def progress(i: int, total: int, label: str = "") -> None:
    """A one-line progress bar on stderr."""
    width = 30
    done = int(width * i / max(total, 1))
    sys.stderr.write(f"\r{label} [{'#' * done}{'.' * (width - done)}] {i}/{total}")
    if i >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def collect_demonstrations(env, policy, n_episodes: int, seed: int, path: str | None = None,
                           options: dict | None = None, show_progress: bool = False) -> dict:
    """Roll out `n_episodes` (seeds seed, seed+1, …) and return (and save as .npz) observations,
    next_observations, physical actions and actions_normalized (the [-1, 1] box of NormalizedAction),
    rewards, episode_starts, terminals and returns: what behaviour cloning and buffer seeding read; and
    env_signature, the env's reward_signature() as JSON (what its rewards and transitions depend on: an
    off-policy learner seeded with the file checks it against its own env)."""
    obs, nxt, acts, acts_n, rews, starts, terms, rets = [], [], [], [], [], [], [], []
    inner = env.unwrapped
    low, high = inner._low, inner._high
    for i in range(n_episodes):
        traj = rollout(env, policy, seed=seed + i, options=options)
        obs.append(traj.observations[:-1])
        nxt.append(traj.observations[1:])
        acts.append(traj.actions)
        acts_n.append(to_normalized(traj.actions, low, high))
        t = np.zeros(traj.length, dtype=bool)
        t[-1] = True
        terms.append(t)
        rews.append(traj.rewards)
        s = np.zeros(traj.length, dtype=bool)
        s[0] = True
        starts.append(s)
        rets.append(traj.episode_return)
        if show_progress:
            progress(i + 1, n_episodes, "demonstrations")
    data = {"observations": np.concatenate(obs).astype(np.float32),
            "next_observations": np.concatenate(nxt).astype(np.float32), "actions": np.concatenate(acts),
            "actions_normalized": np.concatenate(acts_n).astype(np.float32), "rewards": np.concatenate(rews),
            "episode_starts": np.concatenate(starts), "terminals": np.concatenate(terms), "returns": np.array(rets)}
    if hasattr(inner, "reward_signature"):
        data["env_signature"] = np.array(json.dumps(inner.reward_signature()))
    if path is not None:
        np.savez_compressed(path, **data)
    return data
