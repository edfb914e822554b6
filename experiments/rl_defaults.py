"""Which PPO training defaults learn on these tasks: a measured comparison on training seeds (issue 18.1).

    python experiments/rl_defaults.py [--steps 1000000] [--seeds 0 1] [--workers 1] [--out results/rl_defaults]

Car at w_t/w_e = 1, PPO on the native vector env, each configuration × training seed a run directory
(restartable: finished runs are skipped). Every run is evaluated unshaped on the paper's start and on 50
random starts (seeds disjoint from training); J* of BO-DDP from the paper's start is the reference.
Writes defaults.json, defaults.md and learning_curves.png.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ENV_ID, RATIO = "BODDP-Car-v0", 1.0
EVAL_FIXED, EVAL_RANDOM, N_RANDOM = 50_000, 60_000, 50
BIG = {"n_envs": 8, "n_steps": 1024, "batch_size": 512, "learning_rate": "lin_3e-4",
       "policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [256, 256]}}}
CONFIGS = {
    "yaml (shaping on)": ({}, {}),
    "shaping off": ({}, {"reward_shaping": None}),
    "shaping off, 8x1024, lin lr, vf 256": (BIG, {"reward_shaping": None}),
    "shaping off, 8x1024, lin lr, vf 256, no reward clip": (dict(BIG, normalize={"clip_reward": 1e9}),
                                                           {"reward_shaping": None}),
    "shaping on, 8x1024, lin lr, vf 256": (BIG, {}),
}


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name).strip("-").replace("--", "-")


def run(job: dict) -> dict:
    from planners.rl.evaluate import evaluate_run
    from planners.rl.train import train

    out = Path(job["dir"])
    if (out / "eval.json").exists():
        return json.loads((out / "eval.json").read_text())
    hp, env_kwargs = CONFIGS[job["config"]]
    if not (out / "result.json").exists():
        train("ppo", ENV_ID, out, job["steps"], seed=job["seed"], env_kwargs={"w_t_over_w_e": RATIO, **env_kwargs},
              hyperparams=hp, eval_freq=job["steps"] // 20, n_eval_episodes=1)
    fixed = evaluate_run(out, episodes=1, seed=EVAL_FIXED)
    rand = evaluate_run(out, episodes=N_RANDOM, seed=EVAL_RANDOM, randomize_start=True)
    record = {"config": job["config"], "seed": job["seed"], "steps": job["steps"],
              "J_fixed": -fixed["return_mean"], "terminal_error_fixed": fixed["terminal_error_mean"],
              "J_random_median": float(np.median(-np.array(rand["returns"]))), "success_random": rand["success_rate"],
              "train": json.loads((out / "result.json").read_text())}
    (out / "eval.json").write_text(json.dumps(record, indent=1))
    print(f"{job['config']:55s} seed {job['seed']}: J {record['J_fixed']:.4g}, random-start median J "
          f"{record['J_random_median']:.4g}, success {100 * record['success_random']:.0f}%", flush=True)
    return record


def reference_J() -> float:
    from planners import car_problem, solve

    return solve(car_problem(RATIO)).cost


def write(records: list[dict], out: Path, J_star: float) -> None:
    from planners.rl.stats import plateau

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [f"PPO on {ENV_ID}, w_t/w_e = {RATIO:g}, {records[0]['steps']:,} env steps per run; BO-DDP J* = "
             f"{J_star:.4f}. J from the paper's start (median over seeds, each seed's value), the median J over "
             f"{N_RANDOM} random starts and the success rate (terminal error < 0.1) there.", "",
             "| configuration | seeds | J, paper's start: median (per seed) | J / J* | random starts: median J | success "
             "| curve flat at the end (seeds) |",
             "|---|---|---|---|---|---|---|"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for config in CONFIGS:
        rows = [r for r in records if r["config"] == config]
        if not rows:
            continue
        J = np.array([r["J_fixed"] for r in rows])
        flats = []
        for r in rows:
            path = out / slug(config) / f"seed{r['seed']}" / "evaluations.npz"
            if path.exists():
                ev = np.load(path)
                flats.append(plateau(ev["timesteps"], -ev["results"].mean(axis=1))["flat"])
        lines.append(f"| {config} | {len(rows)} | {np.median(J):.4g} ({', '.join(f'{j:.3g}' for j in J)}) | "
                     f"{np.median(J) / J_star:.3g} | {np.median([r['J_random_median'] for r in rows]):.4g} | "
                     f"{100 * np.mean([r['success_random'] for r in rows]):.0f} % | "
                     f"{sum(f is True for f in flats)} of {len(flats)} |")
        for i, r in enumerate(rows):
            path = out / slug(config) / f"seed{r['seed']}" / "evaluations.npz"
            if path.exists():
                ev = np.load(path)
                ax.plot(ev["timesteps"], -ev["results"].mean(axis=1), color=f"C{list(CONFIGS).index(config)}",
                        alpha=0.8, label=config if i == 0 else None)
    ax.axhline(J_star, color="k", ls="--", lw=1, label="BO-DDP J*")
    ax.set_yscale("log")
    ax.set_xlabel("env steps")
    ax.set_ylabel("J from the paper's start (eval callback)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=110)
    (out / "defaults.md").write_text("\n".join(lines) + "\n")
    (out / "defaults.json").write_text(json.dumps({"J_star": J_star, "runs": records}, indent=1))


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("results/rl_defaults"))
    parser.add_argument("--summarize", action="store_true", help="only tabulate the runs that have finished")
    args = parser.parse_args(argv)
    jobs = [{"config": c, "seed": s, "steps": args.steps, "dir": str(args.out / slug(c) / f"seed{s}")}
            for s in args.seeds for c in args.configs]
    if args.summarize:
        jobs = [j for j in jobs if (Path(j["dir"]) / "eval.json").exists()]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            records = list(pool.map(run, jobs))
    else:
        records = [run(job) for job in jobs]
    write(records, args.out, reference_J())
    print((args.out / "defaults.md").read_text())
    return records


if __name__ == "__main__":
    main()
