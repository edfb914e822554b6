"""Datasets in the ecosystem's format: the planner's demonstrations and DAgger's aggregate as Minari
datasets (the Farama convention for offline RL), besides the project's .npz files.

A demonstrations file (`planners.rollouts.collect_demonstrations`) holds transitions: each episode
becomes a Minari episode with its observations (N+1), physical actions, rewards and the terminal flag.
A DAgger dataset.npz holds the planner's labels at the states the learner visited: its Minari episodes
carry the labels as `actions` (what an imitation learner fits), the actions actually executed and the
planner's cost-to-go in `infos` ("executed_action", "expert_J"); rewards are those of the executed steps.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def _episodes(data) -> list[np.ndarray]:
    """Index arrays of each episode: from `episode` ids (DAgger) or `episode_starts` flags (demos)."""
    if "episode" in data:
        ids = np.asarray(data["episode"])
        return [np.flatnonzero(ids == e) for e in np.unique(ids)]
    starts = np.flatnonzero(np.asarray(data["episode_starts"]))
    ends = list(starts[1:]) + [len(data["actions"])]
    return [np.arange(a, b) for a, b in zip(starts, ends)]


def to_minari(source: str | Path | dict, dataset_id: str, env_id: str, env_kwargs: dict | None = None,
              root: str | Path | None = None, algorithm_name: str = "BO-DDP", description: str | None = None):
    """Write `source` (a demos or DAgger .npz, or its loaded dict) as the Minari dataset `dataset_id` (for
    example "boddp/car/bo-ddp-demos-v0") under `root` (default: Minari's own, $MINARI_DATASETS_PATH or
    ~/.minari/datasets). Returns the MinariDataset."""
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    import bo_ddp_gym  # noqa: F401

    data = dict(np.load(source)) if isinstance(source, (str, Path)) else dict(source)
    dagger = "executed_actions" in data
    buffers = []
    for i, idx in enumerate(_episodes(data)):
        obs = np.concatenate([data["observations"][idx], data["next_observations"][idx[-1:]]]).astype(np.float32)
        infos = None
        if dagger:
            infos = {"executed_action": np.concatenate([data["executed_actions"][idx[:1]], data["executed_actions"][idx]]),
                     "expert_J": np.concatenate([data["expert_J"][idx[:1]], data["expert_J"][idx]])}
        buffers.append(EpisodeBuffer(id=i, observations=obs, actions=np.asarray(data["actions"][idx], dtype=np.float32),
                                     rewards=list(np.asarray(data["rewards"][idx], dtype=np.float64)),
                                     terminations=list(np.asarray(data["terminals"][idx], dtype=bool)),
                                     truncations=[False] * len(idx), infos=infos))
    env = gym.make(env_id, **(env_kwargs or {}))
    previous = os.environ.get("MINARI_DATASETS_PATH")
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        import warnings

        with warnings.catch_warnings():  # Minari asks for an author e-mail and a permalink on every dataset
            warnings.filterwarnings("ignore", message=r"`(code_permalink|author|author_email|eval_env)` is set to None")
            return minari.create_dataset_from_buffers(
                dataset_id, buffers, env=env, algorithm_name=algorithm_name + (" (DAgger labels)" if dagger else ""),
                author="bo-ddp-gym", description=description or (
                    "BO-DDP labels at the states a DAgger learner visited" if dagger else
                    "BO-DDP demonstrations (the planner's feedback policy)"),
                action_space=env.action_space, observation_space=env.observation_space)
    finally:
        if root is not None:
            if previous is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = previous
