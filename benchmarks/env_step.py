"""Environment throughput: single envs, SyncVectorEnv and the native vector env side by side, and PPO
training speed on the car with the native vector env against today's DummyVecEnv path (1 torch thread).

Usage: python benchmarks/env_step.py [--steps 20000] [--reps 5] [--ppo-steps 32768] [--out results]
Random actions in the physical box; each figure is the median over repetitions of env steps per second
(a vector env's K envs count K steps per call), all contenders in one run, one after another.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import bo_ddp_gym  # noqa: E402,F401


TARGETS_1024 = {"BODDP-Car-v0": 1_000_000, "BODDP-Quadcopter-v0": 300_000, "BODDP-CartPole-v0": None}
NATIVE_K = (1, 64, 1024)
SYNC_K = 64


def single_rate(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def vector_rate(env, actions: np.ndarray) -> float:
    """actions (calls, K, m+1); autoreset is the vector env's own."""
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - t0)


def median_rate(fn, reps: int) -> float:
    fn()  # warm-up
    return float(np.median([fn() for _ in range(reps)]))


def env_rows(steps: int, reps: int) -> dict:
    rows = {}
    for env_id in TARGETS_1024:
        raw = gym.make(env_id).unwrapped
        low, high = raw._low, raw._high
        rng = np.random.default_rng(0)
        single = rng.uniform(low, high, (steps, low.size)).astype(np.float32)
        row = {"single_raw": median_rate(lambda: single_rate(raw, single), reps),
               "single_gym_make": median_rate(lambda: single_rate(gym.make(env_id), single), reps)}
        sync = gym.make_vec(env_id, num_envs=SYNC_K, vectorization_mode="sync")
        acts = rng.uniform(low, high, (max(steps // SYNC_K, 20), SYNC_K, low.size))
        row[f"sync_{SYNC_K}"] = median_rate(lambda: vector_rate(sync, acts), reps)
        for K in NATIVE_K:
            native = gym.make_vec(env_id, num_envs=K, vectorization_mode="vector_entry_point")
            acts = rng.uniform(low, high, (max(steps // K, 200), K, low.size))
            row[f"native_{K}"] = median_rate(lambda: vector_rate(native, acts), reps)
        row["native_1024_over_single"] = row["native_1024"] / row["single_raw"]
        row["target_native_1024"] = TARGETS_1024[env_id]
        rows[env_id] = row
        print(f"{env_id:22s} single {row['single_raw']:9.0f}  sync[{SYNC_K}] {row[f'sync_{SYNC_K}']:9.0f}  "
              + "  ".join(f"native[{K}] {row[f'native_{K}']:10.0f}" for K in NATIVE_K)
              + f"  ({row['native_1024_over_single']:.0f}× single)", flush=True)
    return rows


def ppo_rates(total: int, n_envs: int = 8) -> dict:
    """PPO on the car, the same hyperparameters on both env paths; the env's share of the wall time is
    measured by timing every step_wait/reset of the VecEnv inside VecNormalize."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper, VecNormalize

    from bo_ddp_gym.wrappers import make_sb3_env, make_sb3_vec_env

    torch.set_num_threads(1)

    class Timed(VecEnvWrapper):
        spent = 0.0

        def reset(self):
            t0 = time.perf_counter()
            obs = self.venv.reset()
            Timed.spent += time.perf_counter() - t0
            return obs

        def step_wait(self):
            t0 = time.perf_counter()
            out = self.venv.step_wait()
            Timed.spent += time.perf_counter() - t0
            return out

    paths = {"native (make_sb3_vec_env)": lambda: make_sb3_vec_env("BODDP-Car-v0", n_envs),
             "DummyVecEnv of make_sb3_env": lambda: DummyVecEnv([lambda: make_sb3_env("BODDP-Car-v0")] * n_envs)}
    out = {}
    for name, make in paths.items():
        Timed.spent = 0.0
        venv = VecNormalize(Timed(make()), gamma=1.0)
        model = PPO("MlpPolicy", venv, n_steps=512, batch_size=256, gamma=1.0, seed=0, verbose=0, device="cpu")
        t0 = time.perf_counter()
        model.learn(total_timesteps=total)
        wall = time.perf_counter() - t0
        out[name] = {"steps_per_s": total / wall, "env_fraction": Timed.spent / wall, "n_envs": n_envs,
                     "n_steps": 512, "timesteps": total}
        print(f"PPO on the car, {name}: {total / wall:.0f} env steps/s, env {100 * Timed.spent / wall:.0f} % of the time",
              flush=True)
    return out


def markdown(result: dict) -> str:
    lines = [f"Measured {result['date']} (`python benchmarks/env_step.py`), env steps per second, median of "
             f"{result['reps']} runs, one core:", "",
             "| env | single env | SyncVectorEnv K=64 | native K=1 | native K=64 | native K=1024 | native 1024 / single | target K=1024 |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for env_id, r in result["envs"].items():
        target = f"{r['target_native_1024']:,}" if r["target_native_1024"] else "-"
        lines.append(f"| {env_id} | {r['single_raw']:,.0f} | {r['sync_64']:,.0f} | {r['native_1']:,.0f} | "
                     f"{r['native_64']:,.0f} | {r['native_1024']:,.0f} | {r['native_1024_over_single']:.0f}× | {target} |")
    if result.get("ppo"):
        lines += ["", "| PPO on BODDP-Car-v0 (8 envs, n_steps 512, batch 256) | env steps/s | env share of the time |",
                  "|---|---:|---:|"]
        for name, r in result["ppo"].items():
            lines.append(f"| {name} | {r['steps_per_s']:,.0f} | {100 * r['env_fraction']:.0f} % |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--ppo-steps", type=int, default=32768)
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    result = {"date": datetime.date.today().isoformat(), "reps": args.reps, "envs": env_rows(args.steps, args.reps)}
    if args.ppo_steps:
        result["ppo"] = ppo_rates(args.ppo_steps)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "env_step.json").write_text(json.dumps(result, indent=2))
    (args.out / "env_step.md").write_text(markdown(result))
    print(markdown(result))
    return result


if __name__ == "__main__":
    main()
