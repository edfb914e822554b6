"""Issue 5's robustness study: open loop vs DDP feedback vs MPC when the plant is not the plan's model.

Plants: the exact ODE (`integrator="exact"`), the Taylor plant with seeded process noise
x += σ·sqrt(τ)·ε at several σ, and (quadcopter) a plant whose mass or arm length differ from the
planner's model (env keyword plant=). For each (system, plant, mode) over --seeds episodes: return, terminal
error, success rate (terminal error < --tol) and planning time per step. Writes JSON, a Markdown table
and a PNG into --out.  python experiments/robustness.py [--quick] [--seeds 20] [--out results/robustness]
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
from planners.policy import BODDPPolicy  # noqa: E402
from planners.rollouts import progress, rollout  # noqa: E402

SYSTEMS = {"car": ("BODDP-Car-v0", {"w_t_over_w_e": 1.0}), "quadcopter": ("BODDP-Quadcopter-v0", {"w_t_over_w_e": 199.0})}
MODES = ("open_loop", "feedback", "mpc")


# Parameter mismatch (issue 18.6): the simulated quadcopter's mass or arm length differ from the planner's
# model by 5-10 % (env keyword plant=; the task, its costs and bounds stay nominal). +10 % mass is not in the
# list: its hover speed, 651 rad/s, is above the rotors' 650 rad/s bound, so no controller can hover. The
# car is kinematic (no physical constants to mismatch).
MISMATCH = {"quadcopter": [("mass +5 %", {"mass": 0.468 * 1.05}), ("mass −10 %", {"mass": 0.468 * 0.9}),
                           ("arm length −10 %", {"arm_length": 0.225 * 0.9})]}


def plants(quick: bool, system: str | None = None) -> list[tuple[str, dict]]:
    """(name, env keywords) of the off-nominal plants: the exact ODE, process noise at several σ and, for
    a system with physical parameters, the MISMATCH plants."""
    sigmas = [0.01, 0.05] if quick else [0.01, 0.03, 0.1]
    out = [("exact ODE", {"integrator": "exact"})] + [(f"noise σ={s:g}", {"noise": s}) for s in sigmas]
    mismatch = MISMATCH.get(system, []) if system else []
    return out + [(name, {"plant": p}) for name, p in (mismatch[:1] if quick else mismatch)]


def run(args) -> list[dict]:
    rows = []
    seeds = list(range(1000, 1000 + args.seeds))
    systems = args.systems
    total = sum(len(plants(args.quick, system)) for system in systems) * len(MODES)
    done = 0
    for system in systems:
        env_id, base = SYSTEMS[system]
        kw = dict(base)
        if args.quick:
            kw["horizon"] = 30
        for plant_name, plant_kw in plants(args.quick, system):
            for mode in MODES:
                env = gym.make(env_id, **kw, **plant_kw)
                policy = BODDPPolicy(env, mode=mode, mpc_max_iter=args.mpc_iter)
                t0 = time.perf_counter()
                trajs = [rollout(env, policy, seed=s) for s in seeds]
                wall = time.perf_counter() - t0
                R = np.array([t.episode_return for t in trajs])
                E = np.array([t.terminal_error for t in trajs])
                steps = sum(t.length for t in trajs)
                plan_t = policy.planning_times
                rows.append({"system": system, "plant": plant_name, "mode": mode, "return_mean": float(R.mean()),
                             "return_std": float(R.std()), "terminal_error_mean": float(E.mean()),
                             "terminal_error_std": float(E.std()), "success_rate": float(np.mean(E < args.tol)),
                             "planning_time_per_step_ms": 1000 * float(np.sum(plan_t)) / steps,
                             "episodes": len(seeds), "wall_s": wall})
                done += 1
                progress(done, total, "robustness")
    return rows


def write(rows: list[dict], args) -> None:
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(rows, indent=2))
    lines = [f"| system | plant | mode | return (mean ± std) | terminal error | success (< {args.tol:g}) | plan ms/step |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['system']} | {r['plant']} | {r['mode']} | {r['return_mean']:.4g} ± {r['return_std']:.2g} | "
                     f"{r['terminal_error_mean']:.3g} ± {r['terminal_error_std']:.2g} | {100 * r['success_rate']:.0f}% | "
                     f"{r['planning_time_per_step_ms']:.2f} |")
    (out / "robustness.md").write_text("\n".join(lines) + "\n")
    from planners.plotting import pyplot, save_figure

    plt = pyplot()

    systems = sorted({r["system"] for r in rows}, key=list(SYSTEMS).index)
    fig, axes = plt.subplots(1, len(systems), figsize=(6 * len(systems), 4), squeeze=False)
    for ax, system in zip(axes[0], systems):
        sub = [r for r in rows if r["system"] == system]
        plant_names = list(dict.fromkeys(r["plant"] for r in sub))
        width = 0.25
        for i, mode in enumerate(MODES):
            vals = [next(r for r in sub if r["plant"] == p and r["mode"] == mode) for p in plant_names]
            ax.bar(np.arange(len(plant_names)) + (i - 1) * width, [v["terminal_error_mean"] for v in vals], width,
                   yerr=[v["terminal_error_std"] for v in vals], label=mode, capsize=3)
        ax.set_xticks(np.arange(len(plant_names)), plant_names, fontsize=8, rotation=25, ha="right")
        ax.set_yscale("log")
        ax.set_ylabel("terminal error |x_N − x_target|")
        ax.set_title(f"{system}: {sub[0]['episodes']} seeds")
        ax.axhline(args.tol, color="k", ls="--", lw=1, label=f"success tolerance {args.tol:g}")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    save_figure(fig, out / "robustness.png")
    print("\n".join(lines))


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--systems", nargs="+", default=list(SYSTEMS), choices=list(SYSTEMS))
    parser.add_argument("--mpc-iter", type=int, default=10)
    parser.add_argument("--tol", type=float, default=0.1)
    parser.add_argument("--quick", action="store_true", help="N = 30, 2 seeds, two noise levels")
    parser.add_argument("--out", type=Path, default=Path("results/robustness"))
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds = min(args.seeds, 2)
    rows = run(args)
    write(rows, args)
    return rows


if __name__ == "__main__":
    main()
