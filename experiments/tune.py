"""Hyperparameter search with a stated budget (issue 18.2): Optuna TPE with median pruning, training seeds only.

    python experiments/tune.py --algo ppo --env BODDP-Car-v0 --ratio 1 --trials 40 --steps 300000 \
        [--out results/tuning] [--storage sqlite:///results/tuning/ppo-car.db]

Each trial trains one agent (training seed 0) for --steps env steps on the native vector env, reporting
J from the paper's start (unshaped, evaluated by the training run's own evaluation env) at 5 points so that
the median pruner can stop weak trials early. A completed trial's objective is log of the mean J over the
paper's start and --random-starts random starts drawn from TUNING_SEED (never the comparison's evaluation
seeds 60000+, experiments/rl_vs_ddp.py), so that the search does not fit the one fixed start; J spans orders
of magnitude, hence the log. The study is restartable through its storage (a finished trial is never re-run).
--trials counts different settings: a trial that repeats an earlier one's (training is deterministic) is
recorded as `repeat_of` and not counted.
Writes search.json and search.csv (every trial: parameters, J, state) and search.png (J per trial, best so
far); the best parameters are printed in the YAML format of planners/rl/hyperparams/*.yml.
Off-policy learners (SAC, TD3, their sbx twins) search learning rate, batch, warm-up, target update τ, width,
shaping and reward clip (and SAC's entropy-weight start) at the YAML's one gradient step per env step.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402



TUNING_SEED = 30_000  # random starts of the objective: disjoint from training (0+) and the comparison (60000+)
QUICK = {"n_envs": 2, "n_steps": 64, "batch_size": 64}  # --quick: a tiny rollout, so the tests take seconds


def sample(trial, algo: str, quick: bool = False) -> tuple[dict, dict]:
    """(hyperparameter overrides, env keyword overrides) of one trial."""
    env = {"reward_shaping": trial.suggest_categorical("reward_shaping", ["none", "potential"])}
    env["reward_shaping"] = None if env["reward_shaping"] == "none" else env["reward_shaping"]
    clip = trial.suggest_categorical("clip_reward", [10.0, 1e9])
    width = trial.suggest_categorical("width", [64, 128, 256])
    lr = trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True)
    hp: dict = {"normalize": {"clip_reward": clip}}
    if algo == "ppo":
        hp |= {"n_envs": trial.suggest_categorical("n_envs", [4, 8, 16]),
               "n_steps": trial.suggest_categorical("n_steps", [256, 512, 1024, 2048]),
               "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
               "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
               "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 1.0]),
               "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
               "learning_rate": f"lin_{lr}" if trial.suggest_categorical("lr_schedule", ["lin", "const"]) == "lin" else lr,
               "policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [width, width]}}}
        if quick:
            hp |= QUICK
    else:
        hp |= {"learning_rate": lr, "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
               "learning_starts": trial.suggest_categorical("learning_starts", [100, 1000, 5000]),
               "tau": trial.suggest_categorical("tau", [0.005, 0.02]),
               "policy_kwargs": {"net_arch": [width, width]}}
        if algo in ("sac", "sbx-sac", "sbx-tqc"):   # the entropy weight's start: SB3's 1.0 ("auto") dwarfs
            # normalized per-step rewards of ~1e-2 here (issue 18), so smaller starts are searched too
            hp["ent_coef"] = trial.suggest_categorical("ent_coef", ["auto", "auto_0.1", "auto_0.01"])
        if algo in ("td3", "sbx-td3"):   # its Gaussian exploration noise (normalized actions; rl-zoo3 tunes
            # noise_std too); added 2026-12-19, after the car's search (which kept 0.1)
            hp["action_noise_std"] = trial.suggest_categorical("action_noise_std", [0.05, 0.1, 0.2, 0.3])
    return hp, env


def objective(trial, algo: str, env_id: str, ratio: float, steps: int, out: Path, quick: bool = False,
              random_starts: int = 10) -> float:
    """Train one trial, reporting log J from the paper's start after each of 5 evaluations (the median pruner
    may stop it); a finished trial scores log mean J over the paper's start and `random_starts` random ones."""
    import optuna
    from stable_baselines3.common.callbacks import BaseCallback

    from planners.rl.train import train

    hp, env = sample(trial, algo, quick)
    if quick:
        env["horizon"] = 20
    reports: list[float] = []

    class Report(BaseCallback):
        def _on_step(self) -> bool:
            J = -float(self.parent.last_mean_reward)
            reports.append(math.log(max(J, 1e-12)))
            trial.report(reports[-1], step=len(reports))
            return not trial.should_prune()

    run = out / "trials" / f"trial_{trial.number}"
    train(algo, env_id, run, steps, seed=0,
          env_kwargs={"w_t_over_w_e": ratio, **env}, hyperparams=hp, eval_freq=max(steps // 5, 1),
          n_eval_episodes=1, after_eval=Report())
    if trial.should_prune():
        raise optuna.TrialPruned()
    if random_starts <= 0:
        return reports[-1]
    from planners.rl.evaluate import evaluate_run

    fixed = -np.array(evaluate_run(run, episodes=1)["returns"])
    rand = -np.array(evaluate_run(run, episodes=random_starts, seed=TUNING_SEED, randomize_start=True)["returns"])
    J = np.concatenate([fixed, rand])
    trial.set_user_attr("J_fixed", float(fixed[0]))
    trial.set_user_attr("J_random_mean", float(rand.mean()))
    return math.log(max(float(J.mean()), 1e-12))


def write(study, out: Path, trials_asked: int | None = None) -> None:
    """search.json/.csv/.png of the study so far. `trials_asked`: the search's --trials; the record says
    whether that many have been completed or pruned (`finished`), so that the docs' generated blocks leave a
    search that is still running out (a fresh checkout, without its record, gives the same blocks)."""
    import optuna

    complete = optuna.trial.TrialState.COMPLETE  # (Optuna gives a pruned trial its last report as its value)
    repeats = repeated_trials(study)
    rows = [{"number": t.number, "state": t.state.name,
             "J": math.exp(t.value) if t.value is not None and t.state == complete else None,
             "J_last_report": math.exp(t.intermediate_values[max(t.intermediate_values)]) if t.intermediate_values else None,
             **t.user_attrs, "params": t.params,
             **({"repeat_of": repeats[t.number]} if t.number in repeats else {})} for t in study.trials]
    best = min((r for r in rows if r["J"] is not None), key=lambda r: r["J"], default=None)  # None: none completed
    record = {"best": best, "trials": rows}
    if trials_asked is not None:
        record |= {"trials_asked": trials_asked, "finished": distinct_settings(study) >= trials_asked}
    (out / "search.json").write_text(json.dumps(record, indent=1, default=str))
    keys = sorted({k for r in rows for k in r["params"]})
    lines = [",".join(["number", "state", "J"] + keys)]
    lines += [",".join([str(r["number"]), r["state"], "" if r["J"] is None else f"{r['J']:.6g}"]
                       + [str(r["params"].get(k, "")) for k in keys]) for r in rows]
    (out / "search.csv").write_text("\n".join(lines) + "\n")
    plot(rows, out)


def plot(rows: list[dict], out: Path) -> None:
    """search.png from the record's trial rows: J per completed trial, pruned trials at their last report,
    the best so far; the legend below the axes, where it hides no trial."""
    from planners.plotting import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.6))
    done = [r for r in rows if r["J"] is not None]
    ax.semilogy([r["number"] for r in done], [r["J"] for r in done], "o", label="completed trial")
    pruned = [r for r in rows if r["state"] == "PRUNED" and r["J_last_report"] is not None]
    ax.semilogy([r["number"] for r in pruned], [r["J_last_report"] for r in pruned], "x", color="0.5",
                label="pruned (J from the paper's start at its last report)")
    best = np.minimum.accumulate([r["J"] for r in done]) if done else []
    ax.semilogy([r["number"] for r in done], best, "-", label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("mean J over the tuning starts")
    repeats = sum("repeat_of" in r for r in rows)
    ax.set_title(f"{out.name}: {len(done)} completed, {len(pruned)} pruned of {len(rows)} trials"
                 + (f" ({repeats} repeat earlier settings)" if repeats else ""), fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "search.png")


def _counted(study) -> list:
    """The completed and pruned trials: the ones --trials counts (a FAIL trial was interrupted)."""
    import optuna

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return [t for t in study.trials if t.state in states]


def repeated_trials(study) -> dict[int, int]:
    """Counted trials whose settings an earlier counted trial already ran: trial number → that earlier
    trial's. Training is deterministic, so a repeat measures nothing new (up to session 20 a restarted search
    re-seeded its sampler with the same seed and re-proposed the settings of its first trials)."""
    first: dict[str, int] = {}
    repeats = {}
    for t in _counted(study):
        key = json.dumps(t.params, sort_keys=True)
        if key in first:
            repeats[t.number] = first[key]
        else:
            first[key] = t.number
    return repeats


def distinct_settings(study) -> int:
    """How many different settings the counted trials ran: what --trials asks for."""
    return len(_counted(study)) - len(repeated_trials(study))


def close_stale_trials(study) -> list[int]:
    """Mark the trials a killed search left RUNNING as FAIL and return their numbers. A restarted search is
    the study's only process (one search per storage), so a RUNNING trial at its start belongs to a process
    that no longer exists; left RUNNING it would stay in the record as if under way. A FAIL trial counts
    neither towards --trials nor as a result; its parameters are sampled afresh by a later trial."""
    import optuna

    stale = [t.number for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]
    for number in stale:
        study.tell(number, state=optuna.trial.TrialState.FAIL)
    return stale


def main(argv=None):
    import optuna

    from planners.rl.setup import TRAINABLE

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=TRAINABLE, default="ppo")
    parser.add_argument("--env", default="BODDP-Car-v0")
    parser.add_argument("--ratio", type=float, default=1.0)
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--steps", type=int, default=300_000, help="env steps per trial")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--random-starts", type=int, default=10,
                        help="random starts (seeds 30000+) in a finished trial's objective; 0: the paper's start only")
    parser.add_argument("--storage", default=None, help="an Optuna storage URL (default: sqlite in --out)")
    parser.add_argument("--quick", action="store_true", help="tiny rollouts and N = 20 (what the tests run)")
    args = parser.parse_args(argv)
    system = "car" if "Car" in args.env else "quadcopter"
    out = args.out or Path("results/tuning") / f"{args.algo}-{system}-{args.ratio:g}"
    out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"sqlite:///{out / 'study.db'}"
    study = optuna.create_study(study_name=out.name, storage=storage, load_if_exists=True, direction="minimize",
                                pruner=optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=1))
    stale = close_stale_trials(study)
    if stale:
        print(f"trials {stale} were left running by a killed search: marked FAIL (not counted, not re-run)")
    # A restart must not replay the sampler's stream from its start (the same seed re-proposes the settings of
    # the first trials): seed it with the number of trials so far, so an uninterrupted search is unchanged.
    study.sampler = optuna.samplers.TPESampler(seed=len(study.trials))
    for _ in range(3):   # --trials different settings; TPE may re-propose a setting of a small space
        remaining = args.trials - distinct_settings(study)
        if remaining <= 0:
            break   # the record is rewritten after every trial, so a long search shows its progress
        study.optimize(lambda t: objective(t, args.algo, args.env, args.ratio, args.steps, out, args.quick,
                                             args.random_starts),
                       n_trials=remaining, callbacks=[lambda s, t: write(s, out, args.trials)])
    write(study, out, args.trials)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if done:   # study.best_value raises while no trial has completed (every one pruned or failed so far)
        best = min(done, key=lambda t: t.value)
        print(f"best J {math.exp(best.value):.5g} with {json.dumps(best.params)}")
    else:
        print(f"no trial completed yet ({len(study.trials)} pruned or failed): nothing to report")
    return study


if __name__ == "__main__":
    main()
