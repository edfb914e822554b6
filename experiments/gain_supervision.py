"""Does the planner's feedback gain help as extra supervision? (issue 18.4, "Sobolev-style, measure whether it helps")

    python experiments/gain_supervision.py [--system car] [--episodes 20] [--weights 0 0.01 0.1 1] [--seeds 3]

Behaviour cloning on one set of BO-DDP demonstrations from random starts (every label with its plan's
first gain K = ∂[u, τ]/∂x, planners.rl.dagger.labelled_episodes), fitted by planners.rl.train.fit_policy
with the gain loss at each weight (0: actions alone) and several fitting seeds, each policy evaluated on
the paper's start and on 30 random starts (the env seeds of the comparison). Writes gain_supervision.json
and .md into --out.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

CELLS = {"car": ("BODDP-Car-v0", 1.0), "quadcopter": ("BODDP-Quadcopter-v0", 199.0)}
EVAL_FIXED, EVAL_RANDOM, N_RANDOM = 50_000, 60_000, 30


def demonstrations(env_id: str, ratio: float, episodes: int, path: Path) -> dict:
    from planners.rl.dagger import labelled_episodes

    if not path.exists():
        eps = labelled_episodes({"env_id": env_id, "env_kwargs": {"w_t_over_w_e": ratio}, "run_dir": None, "beta": 1.0,
                                 "seed0": 1000, "episodes": episodes})
        np.savez_compressed(path, **{k: np.concatenate([e[k] for e in eps])
                                     for k in ("observations", "actions_normalized", "gains_normalized", "states")})
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def fit_and_evaluate(env_id: str, ratio: float, data: dict, weight: float, seed: int, out: Path) -> dict:
    import torch

    from bo_ddp_gym.envs.batch import observation_state_jacobian
    from planners.rl.evaluate import evaluate_run
    from planners.rl.setup import load_hyperparams, make_vec_env
    from planners.rl.train import _build_model, fit_policy

    torch.manual_seed(seed)
    torch.set_num_threads(1)
    hp, cfg = load_hyperparams(env_id, "ppo")
    hp["policy_kwargs"] = {"net_arch": [256, 256]}
    kwargs = {k: v for k, v in {**cfg, "w_t_over_w_e": ratio}.items() if k != "reward_shaping"}
    venv = make_vec_env(env_id, kwargs, 1, seed, training=True)
    model = _build_model("ppo", venv, hp, seed, None)
    n = data["states"].shape[1]
    t0 = time.perf_counter()
    fit_policy(model, "ppo", venv, data["observations"].astype(np.float64), data["actions_normalized"], 100, 1e-3, seed,
               gains=data["gains_normalized"] if weight else None, state_jacobian=observation_state_jacobian(n),
               gain_weight=weight)
    fit_s = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    (out / "config.json").write_text(json.dumps({"algo": "bc", "policy_algo": "ppo", "env_id": env_id,
                                                 "eval_env_kwargs": {"w_t_over_w_e": ratio}}))
    fixed = evaluate_run(out, episodes=1, seed=EVAL_FIXED)
    rand = evaluate_run(out, episodes=N_RANDOM, seed=EVAL_RANDOM, randomize_start=True)
    return {"weight": weight, "seed": seed, "fit_s": fit_s, "J_fixed": -fixed["return_mean"],
            "J_random_median": rand["J_median"], "success_random": rand["success_rate"],
            "terminal_error_median": float(np.median(rand["terminal_errors"]))}


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", choices=list(CELLS), default="car")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.01, 0.1, 1.0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/dagger/gain_supervision"))
    args = parser.parse_args(argv)
    env_id, ratio = CELLS[args.system]
    args.out.mkdir(parents=True, exist_ok=True)
    data = demonstrations(env_id, ratio, args.episodes, args.out / f"{args.system}_demos.npz")
    rows = []
    for w in args.weights:
        for seed in range(args.seeds):
            rows.append(fit_and_evaluate(env_id, ratio, data, w, seed, args.out / "runs" / f"w{w:g}_s{seed}"))
            r = rows[-1]
            print(f"weight {w:g} seed {seed}: J {r['J_fixed']:.4g}, random median J {r['J_random_median']:.4g}, "
                  f"success {100 * r['success_random']:.0f} %", flush=True)
    (args.out / "gain_supervision.json").write_text(json.dumps(rows, indent=1))
    G = np.abs(data["gains_normalized"])
    lines = [f"Behaviour cloning on {len(data['states'])} BO-DDP labels ({args.episodes} expert episodes from random starts, "
             f"{args.system}, w_t/w_e = {ratio:g}) with the planner's gains as extra supervision at each weight "
             f"(`python experiments/gain_supervision.py`); {args.seeds} fitting seeds per weight, each evaluated on the "
             f"paper's start and {N_RANDOM} random starts. |gain| entries (normalized action per state unit): median "
             f"{np.median(G):.2g}, 99 % {np.percentile(G, 99):.2g}, max {G.max():.3g}.", "",
             "| gain weight | J, paper's start: median (per seed) | random starts: median J | success | terminal error (median) |",
             "|---:|---|---:|---:|---:|"]
    for w in args.weights:
        rs = [r for r in rows if r["weight"] == w]
        J = [r["J_fixed"] for r in rs]
        lines.append(f"| {w:g} | {np.median(J):.4g} ({', '.join(f'{j:.4g}' for j in J)}) | "
                     f"{np.median([r['J_random_median'] for r in rs]):.4g} | "
                     f"{100 * np.mean([r['success_random'] for r in rs]):.0f} % | "
                     f"{np.median([r['terminal_error_median'] for r in rs]):.3g} |")
    (args.out / "gain_supervision.md").write_text("\n".join(lines) + "\n")
    print((args.out / "gain_supervision.md").read_text())
    return rows


if __name__ == "__main__":
    main()
