"""Is a DAgger cell's success limited by the fit or by the data? Refit a finished DAgger seed's policy on its
own aggregate with other fit settings and evaluate every refit on the study's starts (issue 18's quadcopter
target: success ≥ 95 % over the random starts, missed at 89 % over the first four seeds).

    python experiments/dagger_refit.py results/dagger/quadcopter-199/seed_4 [--variants scratch-100 ...]
        [--out results/dagger_refit/quadcopter-199-seed_4]

The run directory must still hold its weights and `dataset.npz` (git-ignored: the machine that trained it).
Each variant fits the same aggregate — every label DAgger collected, the planner's action from every state
the learner and the expert visited — so a variant that succeeds more often than the run's own policy shows
that the fit, not the data, was short; one that does not, that more labels (rounds) are the lever:

- `scratch-100`: a fresh network, the run's own fit settings (the control: DAgger's fits continue the
  previous round's weights, this one starts from nothing on the final aggregate);
- `scratch-400`: the same, 4× the epochs;
- `scratch-400-late`: 400 epochs, each sample weighted 1 + 4·k/(N − 1) by its step k, so the last steps —
  whose actions the terminal error depends on most directly — count up to 5×;
- `continue-100`: the run's final network, 100 more epochs (a polish of what DAgger ended with);
- `continue-400`: the same, 400 more epochs (is a longer final fit the lever for a seed that misses?);
- `continue-400-late`: 400 more epochs with the last steps weighted up as in `scratch-400-late`;
- `scratch-400-recent`: a fresh network, 400 epochs, on round 0's expert episodes and the second half of
  the rounds only (do the labels of the early rounds' wild rollouts — states far off the planner's tube,
  where the fit's capacity goes and some label solves do not converge — spoil the fit?);
- `scratch-400-tube`: a fresh network, 400 epochs, on the labels whose planned cost-to-go is at most 2× the
  largest of round 0's expert episodes (the same question asked by state, not by round: only the labels
  inside the expert's own tube of costs; planners.rl.dagger.tube_mask, DAgger's `fit_tube` option).

Every refit is evaluated exactly as `dagger_study.py` evaluates a seed (the paper's start and its 50 random
starts, env seeds 60000 + i) and written with the run's own evaluation to `refit.json` and `refit.md`.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

VARIANTS: dict[str, dict] = {
    "scratch-100": {"init": "scratch", "epochs": 100},
    "scratch-400": {"init": "scratch", "epochs": 400},
    "scratch-400-late": {"init": "scratch", "epochs": 400, "late": 4.0},
    "continue-100": {"init": "final", "epochs": 100},
    "continue-400": {"init": "final", "epochs": 400},
    "continue-400-late": {"init": "final", "epochs": 400, "late": 4.0},
    "scratch-400-recent": {"init": "scratch", "epochs": 400, "recent": 0.5},
    "scratch-400-tube": {"init": "scratch", "epochs": 400, "tube": 2.0},
}


def late_weights(steps: np.ndarray, late: float) -> np.ndarray:
    """Per-sample weights 1 + late·k/(N − 1) for samples at step k of an N-step horizon (N from the data)."""
    steps = np.asarray(steps, dtype=float)
    N = steps.max() + 1
    return 1.0 + late * steps / max(N - 1, 1)


def recent_rounds(rounds: np.ndarray, fraction: float) -> np.ndarray:
    """Mask of the samples of round 0 (the expert's episodes) and of the last `fraction` of the later rounds."""
    rounds = np.asarray(rounds)
    last = int(rounds.max())
    first_kept = last - max(1, int(round(fraction * last))) + 1
    return (rounds == 0) | (rounds >= first_kept)


def refit(run_dir: Path, out: Path, variant: dict, seed: int = 0) -> dict:
    """Fit `variant` on run_dir's dataset.npz into out (a run directory `bo-ddp evaluate` reads); returns the
    fit's record (epochs, seconds, final loss)."""
    import torch

    from planners.rl.dagger import new_learner, tube_mask
    from planners.rl.setup import make_vec_env
    from planners.rl.train import algo_class, fit_policy

    config = json.loads((run_dir / "config.json").read_text())
    algo = config["policy_algo"]
    data = np.load(run_dir / "dataset.npz")
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    if variant["init"] == "final":
        venv = make_vec_env(config["env_id"], config["env_kwargs"], 1, seed, training=True)
        model = algo_class(algo).load(run_dir / "model.zip", env=venv, device="cpu")
    else:
        venv, model, _ = new_learner(config["env_id"], algo, config["env_kwargs"], config["net_arch"], seed)
    keep = recent_rounds(data["round"], variant["recent"]) if variant.get("recent") else np.ones(len(data["round"]), bool)
    if variant.get("tube"):
        keep &= tube_mask(data["expert_J"], data["round"], variant["tube"])
    weights = late_weights(data["steps"][keep], variant["late"]) if variant.get("late") else None
    t0 = time.perf_counter()
    _, losses = fit_policy(model, algo, venv, data["observations"][keep].astype(np.float64),
                           data["actions_normalized"][keep], variant["epochs"], config["lr"], seed, weights=weights)
    fit_s = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    shutil.copy(run_dir / "config.json", out / "config.json")
    return {"fit_s": fit_s, "final_loss": float(losses[-1]), "labels": int(np.sum(keep))}


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished DAgger run directory with dataset.npz and its weights")
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--tol", type=float, default=0.1, help="success: terminal error below this")
    args = parser.parse_args(argv)
    from experiments import dagger_study

    missing = [f for f in ("dataset.npz", "model.zip", "vecnormalize.pkl", "config.json") if not (args.run / f).exists()]
    if missing:
        parser.error(f"{args.run} lacks {', '.join(missing)}: refit needs a finished DAgger run with its weights "
                     "and aggregate (they are not in git; train the seed on this machine first)")
    out = args.out or Path("results/dagger_refit") / f"{args.run.parent.name}-{args.run.name}"
    out.mkdir(parents=True, exist_ok=True)
    ref = json.loads((args.run.parent / "reference.json").read_text()) if (args.run.parent / "reference.json").exists() else None
    rows = [{"variant": "as trained (DAgger's own fits)", **_scores(dagger_study.evaluate_seed(args.run), ref, args.tol)}]
    for name in args.variants:
        vdir = out / name
        record_path = vdir / "refit.json"
        if record_path.exists():   # restartable: a finished variant is read back
            rows.append(json.loads(record_path.read_text()))
            continue
        fit = refit(args.run, vdir, VARIANTS[name])
        (vdir / "final_eval.json").unlink(missing_ok=True)
        row = {"variant": name, **fit, **_scores(dagger_study.evaluate_seed(vdir), ref, args.tol)}
        record_path.write_text(json.dumps(row, indent=1))
        rows.append(row)
        print(f"{name}: success {row['success']:.0%}, J {row['J_fixed']:.6g}, fit {fit['fit_s']:.0f} s", flush=True)
    (out / "refit.json").write_text(json.dumps({"run": str(args.run), "rows": rows}, indent=1))
    (out / "refit.md").write_text(_table(rows, args.run, args.tol))
    print((out / "refit.md").read_text())
    return rows


def _scores(ev: dict, ref: dict | None, tol: float) -> dict:
    err = np.asarray(ev["terminal_error_random"])
    row = {"J_fixed": ev["J_fixed"], "terminal_error_fixed": ev["terminal_error_fixed"],
           "success": float(np.mean(err < tol)), "misses": int(np.sum(err >= tol)), "starts": int(len(err)),
           "terminal_error_median": float(np.median(err))}
    if ref is not None:
        row["J_gap_random_median"] = float(np.median(np.asarray(ev["J_random"]) / np.asarray(ref["J_random"]) - 1))
        row["J_star_fixed"] = ref["J_fixed"]
    return row


def _table(rows: list[dict], run: Path, tol: float) -> str:
    labels = max((r["labels"] for r in rows if "labels" in r), default="?")
    lines = [f"Refits of {run} on its own aggregate ({labels} labels), evaluated on the "
             f"study's starts (success: terminal error < {tol:g} over {rows[0]['starts']} random starts):", "",
             "| fit | success | misses | terminal error, median | J from the paper's start (BO-DDP) | "
             "J / J* − 1, median over the random starts | labels fitted | fit seconds | final loss |",
             "|---|---:|---:|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        star = f" ({r['J_star_fixed']:.6g})" if "J_star_fixed" in r else ""
        gap = f"{100 * r['J_gap_random_median']:+.3f} %" if "J_gap_random_median" in r else "-"
        fit = f"{r['fit_s']:.0f}" if "fit_s" in r else "-"
        loss = f"{r['final_loss']:.2e}" if "final_loss" in r else "-"
        lines.append(f"| {r['variant']} | {100 * r['success']:.0f} % | {r['misses']} | {r['terminal_error_median']:.4f} | "
                     f"{r['J_fixed']:.6g}{star} | {gap} | {r.get('labels', labels)} | {fit} | {loss} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
