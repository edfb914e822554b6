"""RL against BO-DDP when the plant is not the planner's model: where a learned feedback policy could win.

The RL sweep (experiments/rl_vs_ddp.py) evaluates every contender on the plant it was trained and planned
on. Here BO-DDP (open loop, DDP feedback, MPC) and learned policies (BC, PPO; trained by the sweep's own
runner into --out, restartable) meet on the nominal Taylor plant, on the exact ODE, on the Taylor plant
with process noise x += σ·sqrt(τ)·ε and (quadcopter) with its mass or arm length mismatched (the plants of
experiments/robustness.py). Every contender sees the
same evaluation seeds (common random numbers); learned policies are evaluated per training seed and
pooled. Writes rl_robustness.json/.md and rl_robustness.png into --out.
python experiments/rl_robustness.py [--quick] [--system car] [--ratio 1] [--seeds 5] [--out results/rl_robustness]
python experiments/rl_robustness.py --runs results/compare [--dagger-runs results/dagger] --system car --ratio 1

--runs DIR evaluates the learners the comparison sweep trained (DIR/<system>/<ratio>/<learner>/seed_*, every
learner the sweep trains in the cell, the off-policy ones of the headline cells included: `sweep_learners`; the
finished runs only: eval.json, and the weights present or every evaluation already in the run's
off_nominal.json, which the sweep writes when a run finishes since weights are not kept in git) instead
of training short ones; --dagger-runs DIR
takes DAgger's from the DAgger study (DIR/<system>-<ratio>/seed_*, or DIR/seed_* when DIR is one study's
directory such as results/dagger/quadcopter-199-noise0.01; those with final_eval.json) where the sweep has
none. A learner without a finished run is left out and named in the table's note. Each row
carries the inference time per step (a learner's forward pass; a planner's planning spread over the steps).
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from experiments import robustness, rl_vs_ddp  # noqa: E402

PLANNERS = ("bo-ddp-open_loop", "bo-ddp-feedback", "bo-ddp-mpc")
LEARNERS = ("bc", "ppo", "dagger")   # what the study trains itself (without --runs)
EVAL_SEED = 70_000  # disjoint from the training and the sweep's evaluation seeds
EPISODES, QUICK_EPISODES = 10, 2   # evaluation episodes per policy and plant


def plants(quick: bool, system: str | None = None) -> list[tuple[str, dict]]:
    return [("nominal (Taylor)", {})] + robustness.plants(quick, system)


def train_jobs(args) -> list[dict]:
    env_id, _ = rl_vs_ddp.SYSTEMS[args.system]
    b = rl_vs_ddp.budgets(args.quick, args.ppo_steps)
    jobs = []
    for name in LEARNERS:
        for seed in range(args.seeds):
            d = args.out / args.system / rl_vs_ddp._ratio_name(args.ratio) / name / f"seed_{seed}"
            jobs.append({"system": args.system, "env_id": env_id, "ratio": args.ratio, "contender": name, "seed": seed,
                         "dir": str(d), "budgets": b, "env_kwargs": {"horizon": 30} if args.quick else {},
                         "quick": args.quick})
    return jobs


def sweep_learners(system: str, ratio: float) -> tuple[str, ...]:
    """The learners the comparison sweep trains in a cell by default (rl_vs_ddp.jobs_for): its default
    contenders but the planner's, the off-policy ones (SAC, TD3, BC-seeded SAC) in the headline cells only;
    BC first, as in the study's own order (LEARNERS)."""
    learners = [c for c in rl_vs_ddp.default_contenders(system, ratio) if not c.startswith("bo-ddp")]
    return tuple(sorted(learners, key=lambda c: c != "bc"))


def trained_runs(args) -> dict[str, list[str]]:
    """learner → the finished run directories of --runs (and --dagger-runs) for the cell (module docstring)
    that can be evaluated on every plant: their weights are here, or their OFF_NOMINAL file holds every
    evaluation asked for. Finished runs that can be neither are counted in args.unevaluable."""
    ratio = rl_vs_ddp._ratio_name(args.ratio)
    todo, seeds = plants(args.quick, args.system), _eval_seeds(args.episodes)
    found, args.unevaluable = {}, {}
    for name in sweep_learners(args.system, args.ratio):
        cell = args.runs / args.system / ratio / name
        finished = [rl_vs_ddp.run_source(d) for d in sorted(cell.glob("seed_*")) if (d / "eval.json").exists()]
        if not finished and name == "dagger" and args.dagger_runs is not None:
            # a DAgger study's directory itself (e.g. results/dagger/quadcopter-199-noise0.01), or the directory
            # holding the studies, whose <system>-<ratio> is taken
            study = args.dagger_runs if any(args.dagger_runs.glob("seed_*")) else args.dagger_runs / f"{args.system}-{ratio}"
            finished = sorted(d for d in study.glob("seed_*") if (d / "final_eval.json").exists())
        dirs = [d for d in finished if evaluable(d, todo, seeds, args.tol)]
        found[name] = [str(d) for d in dirs]
        if len(dirs) < len(finished):
            args.unevaluable[name] = len(finished) - len(dirs)
    return found


def _weights(run_dir: Path) -> bool:
    return (run_dir / "model.zip").exists() or (run_dir / "policy.pt").exists()


def _eval_seeds(episodes: int) -> list[int]:
    return list(range(EVAL_SEED, EVAL_SEED + episodes))


# A learner's evaluations on the off-nominal plants, kept beside its eval.json in the run directory: the
# weights are not kept in git, so a run trained in an earlier session can only join the study through
# this file (the sweep writes it when a learner run finishes; `ensure_off_nominal`).
OFF_NOMINAL = "off_nominal.json"


def _key(plant_kw: dict, seeds: list[int], tol: float) -> str:
    return json.dumps({"plant": plant_kw, "seed": seeds[0], "episodes": len(seeds), "tol": tol}, sort_keys=True)


def _cached(run_dir: str | Path) -> dict:
    path = Path(run_dir) / OFF_NOMINAL
    return json.loads(path.read_text()) if path.exists() else {}


def evaluable(run_dir: str | Path, todo: list[tuple[str, dict]], seeds: list[int], tol: float) -> bool:
    """Whether `learner_on_plant` can answer for every plant of `todo`: weights, or every evaluation cached."""
    cache = _cached(run_dir)
    return _weights(Path(run_dir)) or all(_key(kw, seeds, tol) in cache for _, kw in todo)


def learner_on_plant(run_dir: str | Path, plant_kw: dict, seeds: list[int], tol: float) -> dict:
    """planners.rl.evaluate.evaluate_run of one finished learner on one plant (episodes on env seeds `seeds`,
    fixed start), read from the run's OFF_NOMINAL file when it holds this evaluation, else evaluated from the
    weights and added to the file. Raises FileNotFoundError when it can be neither."""
    from planners.rl.evaluate import evaluate_run

    cache, key = _cached(run_dir), _key(plant_kw, seeds, tol)
    if key in cache:
        return cache[key]
    if not _weights(Path(run_dir)):
        raise FileNotFoundError(f"{run_dir}: no weights and no cached evaluation on plant {plant_kw} "
                                f"(seeds {seeds[0]}.., {len(seeds)} episodes, tol {tol})")
    res = evaluate_run(run_dir, episodes=len(seeds), seed=seeds[0], tol=tol, env_overrides=plant_kw)
    cache[key] = res
    tmp = Path(run_dir) / (OFF_NOMINAL + ".tmp")
    tmp.write_text(json.dumps(cache, indent=1))
    tmp.replace(Path(run_dir) / OFF_NOMINAL)
    return res


def ensure_off_nominal(run_dir: str | Path, system: str, quick: bool = False, episodes: int | None = None,
                       tol: float = 0.1) -> bool:
    """Evaluate a finished learner on every plant of this study (the defaults of `main`: 10 episodes, 2 with
    quick) into its OFF_NOMINAL file, so that the study can be redone once the weights are gone. Returns
    whether the file now holds them all (False: no weights, and not all cached)."""
    episodes = (QUICK_EPISODES if quick else EPISODES) if episodes is None else episodes
    todo, seeds = plants(quick, system), _eval_seeds(episodes)
    if not evaluable(run_dir, todo, seeds, tol):
        return False
    for _, kw in todo:
        learner_on_plant(run_dir, kw, seeds, tol)
    return True


def evaluate_planner(mode: str, env_id: str, env_kwargs: dict, seeds: list[int], tol: float, mpc_iter: int) -> dict:
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rl.evaluate import summarize
    from planners.rollouts import rollout

    env = gym.make(env_id, **env_kwargs)
    policy = BODDPPolicy(env, mode=mode, mpc_max_iter=mpc_iter)
    t0 = time.perf_counter()
    trajs = [rollout(env, policy, seed=s) for s in seeds]
    keys = ("return_mean", "return_std", "terminal_error_mean", "terminal_error_std", "success_rate", "episodes",
            "inference_ms_per_step")
    stats = summarize(trajs, tol)
    J = -stats["return_mean"]   # one policy: its IQM and range over "seeds" are its own J and error
    return ({k: stats[k] for k in keys} | _over_seeds("J", [J])
            | _over_seeds("terminal_error", [stats["terminal_error_mean"]]) | {"wall_s": time.perf_counter() - t0})


def _over_seeds(name: str, values: list[float]) -> dict:
    """A per-training-seed quantity (each seed's mean over the evaluation starts) as the tables report it: the
    values, their interquartile mean and their range (name_seeds, name_iqm, name_min, name_max)."""
    from planners.rl.stats import iqm

    values = [float(v) for v in values]
    return {f"{name}_seeds": values, f"{name}_iqm": iqm(values), f"{name}_min": min(values), f"{name}_max": max(values)}


def evaluate_learner(run_dirs: list[str], overrides: dict, seeds: list[int], tol: float) -> dict:
    """Each training seed on every evaluation seed; success and errors pooled, return std over seeds.

    Besides the pooled mean (which one collapsed seed can own: one car PPO seed at J ~1e4 among seeds near
    10 moves the mean by orders of magnitude), each training seed's J (its mean over the evaluation seeds) and their
    interquartile mean and range, the statistic issue 18 asks for ("mean ± std misleads"); the terminal error
    likewise (its IQM and range over the seeds' mean errors; the mean ± std over seeds stays beside it)."""
    per_seed = [learner_on_plant(d, overrides, seeds, tol) for d in run_dirs]
    R = np.concatenate([r["returns"] for r in per_seed])
    J = [-float(r["return_mean"]) for r in per_seed]
    err = [float(r["terminal_error_mean"]) for r in per_seed]
    return {**_over_seeds("J", J), **_over_seeds("terminal_error", err),
            "return_mean": float(R.mean()), "return_std": float(R.std()),
            "return_std_over_training_seeds": float(np.std(J)),
            "terminal_error_mean": float(np.mean(err)), "terminal_error_std": float(np.std(err)),
            "success_rate": float(np.mean([r["success_rate"] for r in per_seed])), "episodes": int(R.size),
            "training_seeds": len(run_dirs),
            "inference_ms_per_step": float(np.mean([r["inference_ms_per_step"] for r in per_seed]))}


def run(args) -> list[dict]:
    from planners.rollouts import progress

    if args.runs is not None:
        runs = args.trained = trained_runs(args)   # learner → run directories, in the sweep's order
        print("trained runs: " + ", ".join(f"{name} {len(dirs)}" for name, dirs in runs.items()))
    else:
        jobs = train_jobs(args)
        print(f"training {len(jobs)} learner runs (finished ones are skipped)")
        if args.workers > 1:
            with ProcessPoolExecutor(max_workers=args.workers) as pool:
                list(pool.map(rl_vs_ddp.run_one, jobs))
        else:
            for j in jobs:
                rl_vs_ddp.run_one(j)
        runs = {name: [j["dir"] for j in jobs if j["contender"] == name] for name in LEARNERS}
    args.learners = tuple(runs)
    learners = tuple(name for name in runs if runs[name])
    env_id, _ = rl_vs_ddp.SYSTEMS[args.system]
    base = {"w_t_over_w_e": args.ratio} | ({"horizon": 30} if args.quick else {})
    seeds = _eval_seeds(args.episodes)
    args.load = os.getloadavg()[0]   # the inference column is one unpaired timing: say how busy the machine was
    rows, todo = [], plants(args.quick, args.system)
    total, done = len(todo) * (len(PLANNERS) + len(learners)), 0
    for plant_name, plant_kw in todo:
        for name in PLANNERS + learners:
            if name in PLANNERS:
                res = evaluate_planner(name.split("-", 2)[2], env_id, base | plant_kw, seeds, args.tol, args.mpc_iter)
            else:
                res = evaluate_learner(runs[name], plant_kw, seeds, args.tol)
            rows.append({"system": args.system, "ratio": args.ratio, "plant": plant_name, "contender": name, **res})
            done += 1
            progress(done, total, "rl robustness")
    for r in rows:  # the gap to BO-DDP feedback on the same plant
        ref = next(x for x in rows if x["plant"] == r["plant"] and x["contender"] == "bo-ddp-feedback")
        r["J_over_feedback_minus_1"] = r["return_mean"] / ref["return_mean"] - 1.0
        r["J_iqm_over_feedback_minus_1"] = r["J_iqm"] / ref["J_iqm"] - 1.0
    return rows


RUNS = "runs.json"   # with --runs: which run directories the table read, and their OFF_NOMINAL files' digests


def _digest(run_dir: str | Path) -> str | None:
    import hashlib

    path = Path(run_dir) / OFF_NOMINAL
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


def provenance(args) -> dict:
    """What a --runs table was made from (written to RUNS beside it): the cell and evaluation settings, and per
    learner the run directories read with the SHA-256 of each one's OFF_NOMINAL file, so `stale` can tell
    when the sweep's runs have moved on (a raise or a retrain rebuilds a run's file; a new seed finishes)."""
    keys = ("runs", "dagger_runs", "system", "ratio", "quick", "episodes", "tol")
    return {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k in keys},
            "learners": {name: [{"dir": d, "off_nominal_sha256": _digest(d)} for d in dirs]
                         for name, dirs in args.trained.items()}}


def stale(out: Path) -> list[str]:
    """How a --runs table in `out` differs from what the runs it names would give today ([]: it is current):
    a learner's run directories (trained_runs on the recorded settings; paths as recorded, relative to the
    working directory) or a run's OFF_NOMINAL digest. A table without RUNS is reported as such."""
    path = Path(out) / RUNS
    if not path.exists():
        return [f"{out}: no {RUNS} (a --runs table records what it read since session 34)"]
    made = json.loads(path.read_text())
    a = argparse.Namespace(**made["args"])
    a.runs = Path(a.runs)
    a.dagger_runs = None if a.dagger_runs is None else Path(a.dagger_runs)
    now, diffs = trained_runs(a), []
    for name in sorted(set(now) | set(made["learners"])):
        then = {r["dir"]: r["off_nominal_sha256"] for r in made["learners"].get(name, [])}
        today = now.get(name, [])
        if sorted(then) != sorted(today):
            diffs.append(f"{out}: {name} read {len(then)} runs, today's are {len(today)} "
                         f"(added {sorted(set(today) - set(then))}, gone {sorted(set(then) - set(today))})")
        diffs += [f"{out}: {d}/{OFF_NOMINAL} changed since the table was made" for d in sorted(then)
                  if d in today and _digest(d) != then[d]]
    return diffs


def write(rows: list[dict], args) -> None:
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "rl_robustness.json").write_text(json.dumps(rows, indent=2))
    if getattr(args, "trained", None) is not None:
        (out / RUNS).write_text(json.dumps(provenance(args), indent=1) + "\n")
    lines = [f"| plant | contender | J: IQM over training seeds (range) | J IQM / J_feedback − 1 "
             f"| return (mean ± std, all episodes) | terminal error: IQM over training seeds (range) "
             f"| success (< {args.tol:g}) | inference ms/step |",
             "|---|---|---|---|---|---|---|---:|"]
    for r in rows:
        seeds = f" ({r['training_seeds']} seeds)" if "training_seeds" in r else ""
        spread = f" ({r['J_min']:.3g}-{r['J_max']:.3g})" if "training_seeds" in r else ""
        err_spread = f" ({r['terminal_error_min']:.3g}-{r['terminal_error_max']:.3g})" if "training_seeds" in r else ""
        lines.append(f"| {r['plant']} | {r['contender']}{seeds} | {r['J_iqm']:.4g}{spread} | "
                     f"{r['J_iqm_over_feedback_minus_1']:+.2g} | {r['return_mean']:.4g} ± {r['return_std']:.2g} | "
                     f"{r['terminal_error_iqm']:.3g}{err_spread} | "
                     f"{100 * r['success_rate']:.0f}% | {r['inference_ms_per_step']:.3g} |")
    if getattr(args, "load", None) is not None:
        lines += ["", "Inference ms/step: one unpaired timing per row, the planners' made with this table at a "
                  f"1-minute load average of {args.load:.1f} on this machine's {os.cpu_count()} cores, a learner's when its "
                  f"run's evaluation was cached ({OFF_NOMINAL}); a busy machine times the planners up to ~2x slower."]
    skipped = getattr(args, "unevaluable", {})
    missing = [name for name in getattr(args, "learners", LEARNERS)
               if name not in {r["contender"] for r in rows} and name not in skipped]
    if missing:
        lines += ["", "No finished trained run yet, so not in the table: " + ", ".join(missing) + "."]
    if skipped:
        lines += ["", "Finished runs left out (trained in an earlier session: weights gone and no cached "
                  f"off-nominal evaluation, {OFF_NOMINAL}): " + ", ".join(f"{n} {k}" for n, k in skipped.items()) + "."]
    (out / "rl_robustness.md").write_text("\n".join(lines) + "\n")
    plot(rows, args.tol, out / "rl_robustness.png")
    print("\n".join(lines))


def plot(rows: list[dict], tol: float, path: Path) -> None:
    """J and terminal error per plant and contender, each the IQM over training seeds with their range as
    whiskers (tables made before the IQM: J's mean, the error's mean ± std over seeds); log scales, the cell
    named from the rows, the contenders' legend above the panels (inside one it would cover bars)."""
    from planners.plotting import pyplot, save_figure

    plt = pyplot()
    plant_names = list(dict.fromkeys(r["plant"] for r in rows))
    names = list(dict.fromkeys(r["contender"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    width = 0.8 / len(names)
    err_iqm = all("terminal_error_iqm" in r for r in rows)
    for i, name in enumerate(names):
        sub = [next(r for r in rows if r["plant"] == p and r["contender"] == name) for p in plant_names]
        x = np.arange(len(plant_names)) + (i - (len(names) - 1) / 2) * width
        J = np.array([s.get("J_iqm", -s["return_mean"]) for s in sub])   # tables before the IQM: the mean
        lo = np.array([s.get("J_min", j) for s, j in zip(sub, J)])
        hi = np.array([s.get("J_max", j) for s, j in zip(sub, J)])
        # whiskers from the range; clipped at 0, as an IQM of equal values can land a round-off outside them
        axes[0].bar(x, J, width, yerr=np.maximum(0.0, [J - lo, hi - J]), capsize=2, label=name)
        if err_iqm:
            e = np.array([s["terminal_error_iqm"] for s in sub])
            e_err = np.maximum(0.0, [e - [s["terminal_error_min"] for s in sub],
                                     [s["terminal_error_max"] for s in sub] - e])
        else:   # tables before the error's IQM: mean ± std over seeds
            e, e_err = [s["terminal_error_mean"] for s in sub], [s["terminal_error_std"] for s in sub]
        axes[1].bar(x, e, width, yerr=e_err, capsize=2, label=name)
    err_label = "IQM over training seeds (bars: range)" if err_iqm else "mean over training seeds (bars: std)"
    for ax, ylabel in zip(axes, ("cost J: IQM over training seeds (bars: range)",
                                 "terminal error |x_N − x_target|\n" + err_label)):
        ax.set_xticks(np.arange(len(plant_names)), plant_names, fontsize=8, rotation=25, ha="right")
        ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
    axes[1].axhline(tol, color="k", ls="--", lw=1)
    axes[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.01), ncol=3, fontsize=8, frameon=False)
    axes[1].set_title(f"dashed: the success tolerance {tol:g}", fontsize=9)
    fig.suptitle(f"{rows[0]['system']}, w_t/w_e = {rows[0]['ratio']:g}: planned vs learned policies off the nominal plant")
    save_figure(fig, path)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", choices=list(rl_vs_ddp.SYSTEMS), default="car")
    parser.add_argument("--ratio", type=float, default=1.0)
    parser.add_argument("--seeds", type=int, default=5, help="training seeds per learner")
    parser.add_argument("--episodes", type=int, default=EPISODES, help="evaluation episodes (seeds) per policy and plant")
    parser.add_argument("--ppo-steps", type=int, default=100_000)
    parser.add_argument("--mpc-iter", type=int, default=10)
    parser.add_argument("--tol", type=float, default=0.1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="N = 30, one seed, two episodes, two noise levels")
    parser.add_argument("--out", type=Path, default=Path("results/rl_robustness"))
    parser.add_argument("--runs", type=Path, default=None,
                        help="evaluate the comparison sweep's finished learners from this directory (no training)")
    parser.add_argument("--dagger-runs", type=Path, default=None,
                        help="with --runs: DAgger runs of experiments/dagger_study.py where the sweep has none")
    parser.add_argument("--replot", action="store_true",
                        help="redraw rl_robustness.png from --out's rl_robustness.json (nothing evaluated; its rows name the cell)")
    args = parser.parse_args(argv)
    if args.replot:
        rows = json.loads((args.out / "rl_robustness.json").read_text())
        plot(rows, args.tol, args.out / "rl_robustness.png")
        return rows
    if args.dagger_runs is not None and args.runs is None:
        parser.error("--dagger-runs needs --runs")
    if math.isnan(args.ratio) or args.ratio < 0:
        parser.error(f"--ratio must be >= 0, got {args.ratio}")
    if args.quick:
        args.seeds, args.episodes = 1, QUICK_EPISODES
    rows = run(args)
    write(rows, args)
    return rows


if __name__ == "__main__":
    main()
