"""A learner's success rate on fresh random starts: a check of a success target on starts no choice was made on.

    python experiments/success_check.py results/dagger/quadcopter-199-tube2 --episodes 200 [--planner] \
        [--out results/success_check/quadcopter-199-tube2]

Why: the comparison's success rate is measured over its 50 common random starts (env seeds 60000+), and the
headline quadcopter DAgger variant (fit_tube 2) was chosen after seeing results on those same starts, so its
95.6 % there carries a selection effect, and 10 seeds × 50 starts leave a Wilson interval 3.7 points wide.
This evaluates every finished seed of the learner directory (seed_* with final_eval.json and its policy
weights, model.zip) on --episodes random starts from env seeds 80000+, disjoint from training (0+), tuning
(30000+), the comparison (50000, 60000+) and the off-nominal study (70000+). Reported: each seed's success
rate (terminal error < 0.1), the pooled rate with its Wilson interval (episodes as independent draws), and a
percentile bootstrap over seeds of the mean per-seed rate (the seed-to-seed spread the pooled interval
ignores); with --planner also BO-DDP's plan from the same starts (its own success: it ends 0.08-0.1 from the
target on the quadcopter, close to the criterion). Writes check.json and check.md (and planner.json).
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

SEED = 80_000   # env seeds of the fresh starts (see the module docstring for the other ranges)


def finished_seeds(learner: Path) -> list[Path]:
    """seed_* directories that finished (final_eval.json) and still hold their weights (model.zip)."""
    seeds = sorted((d for d in learner.glob("seed_*") if (d / "final_eval.json").exists()),
                   key=lambda d: int(d.name.split("_")[1]))
    missing = [d.name for d in seeds if not (d / "model.zip").exists()]
    if missing:
        raise ValueError(f"{learner}: {', '.join(missing)} have no model.zip (weights are not committed; "
                         "the check needs the machine that trained them)")
    if not seeds:
        raise ValueError(f"{learner}: no finished seed (seed_*/final_eval.json)")
    return seeds


def seed_bootstrap(rates: np.ndarray, reps: int = 10_000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of per-seed rates, resampling seeds with replacement."""
    rng = np.random.default_rng(seed)
    means = rates[rng.integers(0, len(rates), size=(reps, len(rates)))].mean(axis=1)
    alpha = (1 - confidence) / 2
    return float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha))


def planner_reference(run: Path, episodes: int, out: Path, tol: float = 0.1) -> dict:
    """BO-DDP's open-loop plan from each of the same fresh starts, on the env the learner is evaluated on
    (`run`'s config: env_id and eval_env_kwargs): J and terminal error per start, cached in out/planner.json."""
    path = out / "planner.json"
    if path.exists():
        ref = json.loads(path.read_text())
        if ref["episodes"] == episodes and ref["env_seeds"][0] == SEED:
            return ref
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    config = json.loads((run / "config.json").read_text())
    env = gym.make(config["env_id"], **config.get("eval_env_kwargs", {}))
    policy = BODDPPolicy(env, mode="open_loop")
    trajs = []
    for i in range(episodes):
        trajs.append(rollout(env, policy, seed=SEED + i, options={"randomize_start": True}))
        if (i + 1) % 20 == 0:
            print(f"planner: {i + 1} of {episodes} starts", flush=True)
    errors = np.array([t.terminal_error for t in trajs])
    ref = {"episodes": episodes, "env_seeds": [SEED, SEED + episodes - 1], "J": [-t.episode_return for t in trajs],
           "terminal_errors": errors.tolist(), "success_rate": float(np.mean(errors < tol))}
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(ref, indent=1))
    return ref


def check(learner: Path, episodes: int, tol: float = 0.1, planner_out: Path | None = None) -> dict:
    """Every finished seed of `learner` on `episodes` fresh random starts: per-seed and pooled success, and with
    `planner_out` BO-DDP's plan from the same starts (its success, and each seed's J IQM against the plan's)."""
    from planners.rl.evaluate import evaluate_run
    from planners.rl.stats import iqm, wilson_interval

    seeds = finished_seeds(learner)
    ref = planner_reference(seeds[0], episodes, planner_out, tol) if planner_out is not None else None
    ref_iqm = iqm(ref["J"]) if ref is not None else None
    per_seed = []
    for d in seeds:
        r = evaluate_run(d, episodes=episodes, seed=SEED, randomize_start=True, tol=tol)
        per_seed.append({"seed": d.name, "success_rate": r["success_rate"],
                         "terminal_error_median": float(np.median(r["terminal_errors"])), "J_iqm": r["J_iqm"]})
        if ref is not None:
            per_seed[-1]["J_iqm_gap"] = r["J_iqm"] / ref_iqm - 1
        print(f"{d.name}: success {100 * per_seed[-1]['success_rate']:.1f} % over {episodes} starts", flush=True)
    rates = np.array([s["success_rate"] for s in per_seed])
    n = episodes * len(per_seed)
    successes = int(round(float(rates.sum()) * episodes))
    return {"learner": str(learner), "episodes_per_seed": episodes, "env_seeds": [SEED, SEED + episodes - 1],
            "tol": tol, "seeds": per_seed, "success_pooled": successes / n,
            "success_wilson95": list(wilson_interval(successes, n)),
            "success_seed_bootstrap95": list(seed_bootstrap(rates)),
            **({"planner": {"success_rate": ref["success_rate"], "J_iqm": ref_iqm,
                            "terminal_error_range": [min(ref["terminal_errors"]), max(ref["terminal_errors"])]}}
               if ref is not None else {})}


def write(record: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "check.json").write_text(json.dumps(record, indent=1))
    w, b = record["success_wilson95"], record["success_seed_bootstrap95"]
    lines = [f"Success (terminal error < {record['tol']:g}) of `{record['learner']}` on {record['episodes_per_seed']} "
             f"fresh random starts per seed (env seeds {record['env_seeds'][0]}-{record['env_seeds'][1]}, disjoint "
             "from the comparison's):", "",
             "| seed | success | median terminal error | J IQM over the starts (gap to BO-DDP's) |",
             "|---|---:|---:|---:|"]
    lines += [f"| {s['seed']} | {100 * s['success_rate']:.1f} % | {s['terminal_error_median']:.3g} | {s['J_iqm']:.5g}"
              + (f" ({100 * s['J_iqm_gap']:+.2f} %)" if "J_iqm_gap" in s else "") + " |" for s in record["seeds"]]
    lines += ["", f"Pooled over {len(record['seeds'])} seeds × {record['episodes_per_seed']} starts: "
              f"**{100 * record['success_pooled']:.1f} %** (Wilson 95 % {100 * w[0]:.1f}-{100 * w[1]:.1f} %; "
              f"bootstrap over seeds {100 * b[0]:.1f}-{100 * b[1]:.1f} %)."]
    if "planner" in record:
        p = record["planner"]
        lines[-1] += (f" BO-DDP's plan from the same starts: success {100 * p['success_rate']:.1f} %, J IQM "
                      f"{p['J_iqm']:.5g}, terminal errors {p['terminal_error_range'][0]:.3f}-"
                      f"{p['terminal_error_range'][1]:.3f}.")
    (out / "check.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("learner", type=Path, help="a learner directory holding seed_* run directories")
    parser.add_argument("--episodes", type=int, default=200, help="fresh random starts per seed")
    parser.add_argument("--out", type=Path, default=None, help="default: results/success_check/<learner name>")
    parser.add_argument("--planner", action="store_true",
                        help="also BO-DDP's plan from the same starts (cached in OUT/planner.json)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    out = args.out or Path("results/success_check") / args.learner.name
    try:
        record = check(args.learner, args.episodes, planner_out=out if args.planner else None)
    except ValueError as err:
        parser.error(str(err))
    write(record, out)
    print((out / "check.md").read_text())
    return record


if __name__ == "__main__":
    main()
