"""Raw env.step throughput of each environment, and PPO training speed on the car (1 torch thread).

Usage: python benchmarks/env_step.py [--steps 20000] [--ppo-steps 8192] [--out results]
Reports the median over repetitions of steps per second of the unwrapped env (what an RL library
sees below its own wrappers) and of gym.make's wrapped env.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import bo_ddp_gym  # noqa: E402,F401
from bo_ddp_gym.envs import ENV_IDS  # noqa: E402

TARGETS = {"BODDP-Car-v0": 20000, "BODDP-Quadcopter-v0": 10000, "BODDP-CartPole-v0": None}


def steps_per_second(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def ppo_steps_per_second(total: int) -> float:
    import torch
    from stable_baselines3 import PPO

    from bo_ddp_gym.wrappers import make_sb3_env

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", make_sb3_env("BODDP-Car-v0"), n_steps=1024, batch_size=256, seed=0, verbose=0,
                device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=total)
    return total / (time.perf_counter() - t0)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--ppo-steps", type=int, default=8192)
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    rows = {}
    for env_id in ENV_IDS:
        raw = gym.make(env_id).unwrapped
        wrapped = gym.make(env_id)
        actions = np.random.default_rng(0).uniform(raw._low, raw._high, (args.steps, raw._low.size)).astype(np.float32)
        steps_per_second(raw, actions[:1000])  # warm-up
        r = [steps_per_second(raw, actions) for _ in range(args.reps)]
        w = [steps_per_second(wrapped, actions) for _ in range(args.reps)]
        rows[env_id] = {"raw_steps_per_s": float(np.median(r)), "gym_make_steps_per_s": float(np.median(w)),
                        "target": TARGETS[env_id]}
        print(f"{env_id:22s} raw {np.median(r):9.0f} steps/s   gym.make {np.median(w):9.0f} steps/s"
              f"   target {TARGETS[env_id] or '-'}")
    result = {"envs": rows}
    if args.ppo_steps:
        result["ppo_car_steps_per_s"] = ppo_steps_per_second(args.ppo_steps)
        print(f"PPO on BODDP-Car-v0 (1 torch thread, n_steps 1024): {result['ppo_car_steps_per_s']:.0f} steps/s")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "env_step.json").write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
