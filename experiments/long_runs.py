"""The long and side runs on the headline cells (issue 18.3): learning curves and plateau checks of every run under results/rl_long.

    python experiments/long_runs.py [--root results/rl_long]

Each run is `ROOT/<cell>/<variant>/seed_<s>` as `bo-ddp train ... --resume` writes it (evaluations.npz:
the unshaped return from the paper's start at every evaluation; config.json once the run has finished).
Per run: its last evaluation, the best one, and the plateau criterion (planners.rl.stats.plateau: every
evaluation of the last 20 % of training within 2 % of the final one) on the steps trained so far. Writes long_runs.md,
long_runs.json and long_runs.png into ROOT.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from planners.rl.stats import plateau

ROOT = Path(__file__).resolve().parent.parent


def runs(root: Path) -> list[dict]:
    out = []
    for f in sorted(root.glob("*/*/seed_*/evaluations.npz")):
        d = np.load(f)
        steps, J = d["timesteps"], -d["results"].mean(axis=1)
        run = f.parent
        cfg = run / "config.json"
        hp = json.loads(cfg.read_text()).get("hyperparams", {}) if cfg.exists() else {}
        out.append({"cell": run.parent.parent.name, "variant": run.parent.name, "seed": run.name,
                    "steps": steps.tolist(), "J": J.tolist(), "last_J": float(J[-1]), "best_J": float(J.min()),
                    "flat": plateau(steps, J)["flat"],   # None: one evaluation in the last 20 %
                    "finished": cfg.exists(), "learning_rate": hp.get("learning_rate")})
    return out


def reference(cell: str) -> float | None:
    """BO-DDP's J from the paper's start for a cell named like 'car-1' or 'quadcopter-199' (None otherwise)."""
    from planners.cli import parse_ratio
    from planners.problem import PROBLEMS
    from planners.solver import solve

    system, _, ratio = cell.partition("-")
    if system not in PROBLEMS or not ratio:
        return None
    return solve(PROBLEMS[system](parse_ratio(ratio)), warm_start=system == "quadcopter").cost


def write(rows: list[dict], root: Path) -> None:
    from planners.plotting import pyplot, save_figure

    (root / "long_runs.json").write_text(json.dumps(rows, indent=1))
    lines = ["Runs on the headline cells beside the sweep (`python experiments/long_runs.py`; the variant names the learner "
             "and what differs from the YAML): J = −return from the paper's start at each evaluation (every tenth of "
             "the run's budget). Flat: every evaluation of the last 20 % of the "
             "steps trained so far within 2 % of the last one (issue 18.3, read strictly).", "",
             "| cell | variant | seed | env steps so far | J per evaluation | last J | best J | flat | finished |",
             "|---|---|---|---:|---|---:|---:|---|---|"]
    for r in rows:
        curve = ", ".join(f"{j:.4g}" for j in r["J"])
        flat = "— (one evaluation in the last 20 %)" if r["flat"] is None else ("yes" if r["flat"] else "no")
        lines.append(f"| {r['cell']} | {r['variant']} | {r['seed']} | {r['steps'][-1]:,} | {curve} | {r['last_J']:.4g} | "
                     f"{r['best_J']:.4g} | {flat} | {'yes' if r['finished'] else 'no'} |")
    (root / "long_runs.md").write_text("\n".join(lines) + "\n")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for r in rows:
        ax.plot(r["steps"], r["J"], "o-", ms=3, label=f"{r['cell']} {r['variant']} {r['seed']}")
    # BO-DDP's J from the same start: one reference line per cell, told apart by its dash pattern
    for cell, ls in zip(sorted({r["cell"] for r in rows}), ("--", ":", "-.", (0, (5, 1, 1, 1)))):
        J_star = reference(cell)
        if J_star is not None:
            ax.axhline(J_star, color="k", ls=ls, lw=1, label=f"BO-DDP, {cell}: J = {J_star:.4g}")
    ax.set_yscale("log")
    ax.set_xscale("symlog", linthresh=2e4)   # the off-policy runs' 200k steps beside PPO's 5M (and step 0)
    ax.set_xlim(left=0)
    ax.set_xlabel("env steps")
    ax.set_ylabel("J = −return, paper's start")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))   # outside: the curves fill the axes
    ax.set_title("runs beside the sweep (results/rl_long)", fontsize=10)
    save_figure(fig, root / "long_runs.png")


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT / "results" / "rl_long")
    args = parser.parse_args(argv)
    rows = runs(args.root)
    write(rows, args.root)
    for r in rows:
        print(f"{r['cell']} {r['variant']} {r['seed']}: {r['steps'][-1]:,} steps, J {r['last_J']:.4g} (best "
              f"{r['best_J']:.4g}), flat {r['flat']}")
    return rows


if __name__ == "__main__":
    main()
