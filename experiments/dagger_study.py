"""DAgger with BO-DDP as the expert on a headline cell, over training seeds, reported with rliable (issue 18).

    python experiments/dagger_study.py [--system car] [--seeds 10] [--workers 2] [--out results/dagger]
                                       [--gain-weight W] [--rollout-noise SIGMA] [--fit-tube F]

Each training seed is a restartable run directory (a finished seed is skipped). Every seed's final policy
is evaluated on the paper's start and on the same 50 random starts (common random numbers: env seeds
60000 + i), and the planner is solved from each of those starts for its J*; the normalized score is
J*/J per start (1 = the planner's optimum). Writes study.json, study.md and rounds.png (J against labels
and against expert CPU-seconds, per seed, with BO-DDP's J as the reference line).
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

CELLS = {"car": ("BODDP-Car-v0", 1.0), "quadcopter": ("BODDP-Quadcopter-v0", 199.0)}
SETTINGS = {"rounds": 8, "episodes_per_round": 20, "initial_episodes": 50, "epochs": 100, "net_arch": [256, 256],
            "beta": 0.5}
# Rounds per cell: the quadcopter's curve was not flat after 8 (seed 0: in-training success over 20 random
# starts 40 % after round 8, 70 % after 9, 95 % after 10, 100 % after 11), so its study runs 16
ROUNDS = {"car": 8, "quadcopter": 16}
EVAL_RANDOM, N_RANDOM, EVAL_FIXED = 60_000, 50, 50_000
# The study's variants (each a dagger() option; 0 = off) and the suffix of their directory, in this order
VARIANTS = {"gain_weight": "gains", "rollout_noise": "noise", "fit_tube": "tube", "expert_weights": "expert"}


def cell_dir(out: Path, system: str, ratio: float, settings: dict) -> Path:
    """The study's directory for a cell and settings: out/<system>-<ratio>, suffixed by each variant option
    that settings turn on (e.g. results/dagger/quadcopter-199-tube2 for fit_tube 2), so that runs of other
    settings are never pooled in one study (experiments/rl_vs_ddp.py adopts seeds from the same path)."""
    name = f"{system}-{'inf' if math.isinf(ratio) else f'{ratio:g}'}"
    return Path(out) / (name + "".join(f"-{suffix}{_variant_value(settings[k])}" for k, suffix in VARIANTS.items()
                                       if settings.get(k)))


def _variant_value(v) -> str:
    """A variant option's value in a directory name: 2 → "2"; expert_weights {"w_e": 0.01} → "we0.01"."""
    if isinstance(v, dict):
        return "".join(f"{k.replace('_', '')}{v[k]:g}" for k in sorted(v))
    return f"{v:g}"


def reference(env_id: str, ratio: float, out: Path) -> dict:
    """BO-DDP's J from the paper's start and from each common random start (cached in reference.json)."""
    path = out / "reference.json"
    if path.exists():
        return json.loads(path.read_text())
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    env = gym.make(env_id, w_t_over_w_e=ratio)
    policy = BODDPPolicy(env, mode="open_loop")
    fixed = rollout(env, policy, seed=EVAL_FIXED)
    rand = [rollout(env, policy, seed=EVAL_RANDOM + i, options={"randomize_start": True}) for i in range(N_RANDOM)]
    ref = {"J_fixed": -fixed.episode_return, "J_random": [-t.episode_return for t in rand],
           "terminal_error_random": [t.terminal_error for t in rand]}
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(ref, indent=1))
    return ref


def evaluate_seed(run_dir: Path) -> dict:
    from planners.rl.evaluate import evaluate_run

    path = run_dir / "final_eval.json"
    if path.exists():
        return json.loads(path.read_text())
    fixed = evaluate_run(run_dir, episodes=1, seed=EVAL_FIXED)
    rand = evaluate_run(run_dir, episodes=N_RANDOM, seed=EVAL_RANDOM, randomize_start=True)  # seeds EVAL_RANDOM + i
    ev = {"J_fixed": -fixed["return_mean"], "terminal_error_fixed": fixed["terminal_error_mean"],
          "J_random": [-r for r in rand["returns"]], "terminal_error_random": rand["terminal_errors"],
          "inference_ms_per_step": fixed["inference_ms_per_step"]}
    path.write_text(json.dumps(ev, indent=1))
    return ev


def summarize(runs: dict, ref: dict, tol: float = 0.1, runs_dir: Path | None = None) -> dict:
    from planners.rl.dagger import rounds_curve
    from planners.rl.stats import interval_estimates, iqm, normalized_score, plateau, wilson_interval

    seeds = sorted(runs)
    J_fixed = np.array([runs[s]["J_fixed"] for s in seeds])
    scores_random = np.array([normalized_score(runs[s]["J_random"], ref["J_random"]) for s in seeds])  # (seeds, starts)
    scores_fixed = normalized_score(J_fixed, ref["J_fixed"])[:, None]
    est = interval_estimates({"fixed": scores_fixed, "random": scores_random})
    successes = int(sum(np.sum(np.array(runs[s]["terminal_error_random"]) < tol) for s in seeds))
    n = len(seeds) * N_RANDOM
    lo, hi = wilson_interval(successes, n)
    flat = []
    for s in seeds if runs_dir is not None else []:
        rounds = json.loads((runs_dir / f"seed_{s}" / "rounds.json").read_text())
        flat.append(plateau(*rounds_curve(rounds))["flat"])
    per_seed = [float(np.mean(np.array(runs[s]["terminal_error_random"]) < tol)) for s in seeds]
    return {"seeds": seeds, "flat_seeds": flat, "success_per_seed": per_seed,
            "J_star_fixed": ref["J_fixed"], "J_fixed": J_fixed.tolist(), "J_fixed_iqm": iqm(J_fixed),
            "gap_fixed_iqm": iqm(J_fixed) / ref["J_fixed"] - 1, "score": est,
            "success_random": successes / n, "success_random_wilson95": [lo, hi],
            "planner_success_random": float(np.mean(np.array(ref["terminal_error_random"]) < tol))}


def write(summary: dict, out: Path, system: str, ratio: float, runs_dir: Path, settings: dict) -> None:
    from planners.plotting import pyplot, save_figure

    s = summary
    f, r = s["score"]["fixed"], s["score"]["random"]
    which = "" if s["seeds"] == list(range(len(s["seeds"]))) else f" (seeds {', '.join(map(str, s['seeds']))})"
    lines = [f"DAgger with BO-DDP labels, {system} at w_t/w_e = {ratio:g}, {len(s['seeds'])} training seeds{which} "
             f"(settings: {json.dumps(settings)}).", "",
             "| measure | value |", "|---|---|",
             f"| J from the paper's start: IQM over seeds (BO-DDP J*) | {s['J_fixed_iqm']:.4f} ({s['J_star_fixed']:.4f}), "
             f"gap {100 * s['gap_fixed_iqm']:+.2f} % |",
             f"| J per seed | {', '.join(f'{j:.4f}' for j in s['J_fixed'])} |",
             f"| normalized score J*/J, paper's start: IQM [95 % CI] | {f['iqm']:.4f} [{f['iqm_low']:.4f}, {f['iqm_high']:.4f}] |",
             f"| normalized score J*/J, {N_RANDOM} common random starts: IQM [95 % CI] | {r['iqm']:.4f} "
             f"[{r['iqm_low']:.4f}, {r['iqm_high']:.4f}] |",
             f"| success (terminal error < 0.1) over the random starts [Wilson 95 %] | {100 * s['success_random']:.1f} % "
             f"[{100 * s['success_random_wilson95'][0]:.1f}, {100 * s['success_random_wilson95'][1]:.1f}] "
             f"(BO-DDP {100 * s['planner_success_random']:.0f} %) |",
             f"| success per seed | {', '.join(f'{100 * x:.0f} %' for x in s['success_per_seed'])} |",
             f"| learning curve flat at the end (J within 2 % over the last 20 % of labels) | "
             f"{sum(f is True for f in s['flat_seeds'])} of {len(s['flat_seeds'])} seeds |"]   # None: too short
    if s.get("not_continued"):
        lines += ["", f"Not in the table: seeds {', '.join(map(str, s['not_continued']))}, finished with fewer rounds "
                  f"than these settings' {settings['rounds']} and without the saved state to continue from."]
    (out / "study.md").write_text("\n".join(lines) + "\n")
    (out / "study.json").write_text(json.dumps(summary, indent=1))
    plt = pyplot()
    # J per round (what the plateau criterion reads) and success per round: the success over a round's few
    # evaluation starts can still rise where J is flat, which the J panels alone would hide
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for i, seed in enumerate(s["seeds"]):
        rounds = json.loads((runs_dir / f"seed_{seed}" / "rounds.json").read_text())
        J, labels = [rec["J_fixed"] for rec in rounds], [rec["labels"] for rec in rounds]
        color = f"C{i % 10}"
        axes[0].plot(labels, J, "o-", ms=3, alpha=0.7, color=color, label=f"seed {seed}")
        axes[1].plot([rec["expert_cpu_s"] for rec in rounds], J, "o-", ms=3, alpha=0.7, color=color)
        axes[2].plot(labels, [100 * rec["success_random"] for rec in rounds], "o-", ms=3, alpha=0.7, color=color)
        axes[2].plot(labels[-1], 100 * s["success_per_seed"][i], "*", ms=11, color=color)
    for ax, label in zip(axes[:2], ("planner labels (aggregate size)", "expert CPU-seconds")):
        ax.axhline(s["J_star_fixed"], color="k", ls="--", lw=1, label="BO-DDP J*")
        ax.set_yscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("J from the paper's start")
    axes[0].legend(fontsize=7, ncol=2, loc="upper right")   # the seeds, and J* (J ends low: the corner is free)
    axes[1].legend(fontsize=8)
    axes[2].axhline(100 * s["planner_success_random"], color="k", ls="--", lw=1, label="BO-DDP")
    axes[2].plot([], [], "k*", ms=9, label=f"final policy, {N_RANDOM} evaluation starts")
    axes[2].set_xlabel("planner labels (aggregate size)")
    axes[2].set_ylabel("success (terminal error < 0.1) [%]")
    axes[2].set_title("lines: each round's own few random starts", fontsize=9)
    axes[2].set_ylim(-5, 105)
    axes[2].legend(fontsize=8, loc="best")   # not a fixed corner: lower right is where a seed that never succeeds ends
    for ax in axes:
        ax.locator_params(axis="x", nbins=6)   # label counts of five digits would run together
    extra = "".join(f", {k} {settings[k]:g}" for k in ("rounds", "fit_tube", "rollout_noise", "gain_weight")
                    if k in settings)   # what distinguishes a variant's figure from the cell's
    extra += "".join(f", the expert's {k} = {v:g}" for k, v in sorted(settings.get("expert_weights", {}).items()))
    fig.suptitle(f"DAgger, {system}, w_t/w_e = {ratio:g}{extra}: each colour one training seed")
    save_figure(fig, out / "rounds.png")


def _seed_list(text: str) -> list[int]:
    try:
        seeds = sorted({int(t) for t in text.split(",")})
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of seeds") from None
    if seeds[0] < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: seeds are non-negative")
    return seeds


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", choices=list(CELLS), default="car")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--only", type=_seed_list, default=None, metavar="S[,S...]",
                        help="train only these seeds (e.g. one process per core: --only 4, --only 5); the report "
                             "still pools every finished seed below --seeds")
    parser.add_argument("--workers", type=int, default=2, help="labelling worker processes per run")
    parser.add_argument("--backend", choices=["local", "ray"], default="local")
    parser.add_argument("--quick", action="store_true", help="2 rounds of 2 episodes, N = 15, 2 seeds (the tests)")
    parser.add_argument("--out", type=Path, default=Path("results/dagger"))
    parser.add_argument("--summarize", action="store_true", help="only evaluate and report the seeds that have finished")
    parser.add_argument("--gain-weight", type=float, default=0.0,
                        help="the planner's gains as extra supervision (Sobolev); > 0 writes to <cell>-gains<w>")
    parser.add_argument("--rollout-noise", type=float, default=0.0,
                        help="process noise σ of the labelled rollouts (DART-style); > 0 writes to <cell>-noise<σ>")
    parser.add_argument("--fit-tube", type=float, default=0.0,
                        help="fit only labels with cost-to-go <= F x round 0's largest; > 0 writes to <cell>-tube<F>")
    parser.add_argument("--wt-we", type=float, default=None,
                        help="the cell's w_t/w_e (default: the headline cell's, car 1, quadcopter 199; inf allowed)")
    parser.add_argument("--expert-weight", action="append", metavar="KEY=VALUE", default=None,
                        help="the labelling planner's w_e, w_t or w_f in place of the env's (a smoothed expert, "
                             "e.g. w_e=0.01 at --wt-we inf); writes to <cell>-expert<weights>")
    parser.add_argument("--rounds", type=int, default=None, help=f"DAgger rounds (default per cell: {ROUNDS}); "
                        "more than a finished seed has continue it from its saved state (out/resume)")
    parser.add_argument("--restart", action="store_true",
                        help="train a finished seed whose saved state is gone from round 0 with --rounds "
                             "(without it such a seed is reported and kept as it is)")
    args = parser.parse_args(argv)
    from planners.rl.dagger import dagger
    from planners.rl.train import RESUME

    env_id, ratio = CELLS[args.system]
    if args.wt_we is not None:
        if math.isnan(args.wt_we) or args.wt_we < 0:
            parser.error(f"--wt-we must be >= 0 (inf allowed), got {args.wt_we}")
        ratio = args.wt_we
    settings = dict(SETTINGS)
    env_kwargs = {"w_t_over_w_e": ratio}
    if args.quick:
        global N_RANDOM
        N_RANDOM = 3
        settings.update(rounds=1, episodes_per_round=2, initial_episodes=2, epochs=3, net_arch=[32, 32])
        env_kwargs["horizon"] = 15
        args.seeds = min(args.seeds, 2)
    if args.rounds is not None or not args.quick:
        settings["rounds"] = ROUNDS[args.system] if args.rounds is None else args.rounds
    if args.gain_weight:
        settings["gain_weight"] = args.gain_weight
    if args.rollout_noise:
        settings["rollout_noise"] = args.rollout_noise
    if args.fit_tube:
        settings["fit_tube"] = args.fit_tube
    if args.expert_weight:
        from planners.cli import _parse_kwargs
        from planners.rl.dagger import check_settings

        settings["expert_weights"] = _parse_kwargs(args.expert_weight)
        try:
            check_settings(1, 1, 0.5, expert_weights=settings["expert_weights"])
        except ValueError as e:
            parser.error(f"--expert-weight: {e}")
    out = cell_dir(args.out, args.system, ratio, settings)
    runs, blocked = {}, []
    if args.only is not None and max(args.only) >= args.seeds:
        parser.error(f"--only {','.join(map(str, args.only))}: seeds must be below --seeds {args.seeds}")
    for seed in range(args.seeds):
        run_dir = out / f"seed_{seed}"
        report_only = args.summarize or (args.only is not None and seed not in args.only)
        if report_only and not (run_dir / "result.json").exists():
            continue
        finished = json.loads((run_dir / "result.json").read_text()) if (run_dir / "result.json").exists() else None
        done = finished is not None and finished.get("rounds") == settings["rounds"]
        if finished is not None and not done and (report_only or (
                not args.restart and not (run_dir / RESUME / "dagger_state.json").exists())):
            # more rounds for a finished seed continue it from its saved state; without that state dagger()
            # would start over and overwrite the committed seed hours later: keep it, say so (and a summary
            # of these settings does not pool a seed of other rounds with them)
            print(f"seed {seed}: finished with {finished.get('rounds')} rounds, not {settings['rounds']}"
                  + ("" if report_only else f", and its saved state ({run_dir / RESUME}) is gone: kept as it is "
                     "(--restart trains it from round 0)"), flush=True)
            blocked.append(seed)
            continue
        if not done and not report_only:   # new, interrupted, or asked for more rounds: continued by dagger()
            dagger(env_id, run_dir, seed=seed, env_kwargs=env_kwargs, eval_episodes=5 if not args.quick else 1,
                   workers=args.workers, backend=args.backend, **settings)
            # evaluate the final policy again, on the nominal plant and off it (a seed continued with more
            # rounds would otherwise report its earlier policy's cached off-nominal evaluations)
            (run_dir / "final_eval.json").unlink(missing_ok=True)
            (run_dir / "off_nominal.json").unlink(missing_ok=True)
        runs[seed] = evaluate_seed(run_dir)
        if not report_only:   # kept in git for the off-nominal study of a later session (weights are not)
            from experiments.rl_robustness import ensure_off_nominal

            ensure_off_nominal(run_dir, args.system, quick=args.quick)
        print(f"seed {seed}: J {runs[seed]['J_fixed']:.5g}", flush=True)
    if not runs:
        print(f"no seed of {out} has finished with these settings; nothing to report")
        return {"seeds": [], "settings": settings, "not_continued": blocked}
    ref = reference(env_id, ratio, out) if not args.quick else _quick_reference(env_id, env_kwargs, out)
    summary = summarize(runs, ref, runs_dir=out)
    summary["settings"] = settings
    summary["not_continued"] = blocked   # finished seeds asked for more rounds whose state is gone
    write(summary, out, args.system, ratio, out, settings)
    print((out / "study.md").read_text())
    return summary


def _quick_reference(env_id: str, env_kwargs: dict, out: Path) -> dict:
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    env = gym.make(env_id, **env_kwargs)
    policy = BODDPPolicy(env, mode="open_loop")
    rand = [rollout(env, policy, seed=EVAL_RANDOM + i, options={"randomize_start": True}) for i in range(N_RANDOM)]
    return {"J_fixed": -rollout(env, policy, seed=EVAL_FIXED).episode_return,
            "J_random": [-t.episode_return for t in rand], "terminal_error_random": [t.terminal_error for t in rand]}


if __name__ == "__main__":
    main()
