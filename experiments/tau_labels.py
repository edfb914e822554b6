"""Why the minimum-time car is hard to imitate: the step durations τ_k of the planner's labels.

    python experiments/tau_labels.py [--out results/dagger/tau_labels] [--horizon N]

At w_t/w_e = ∞ (w_e = 0) the cost of eq. (9) is w_t·Στ_k + w_f·‖x_N − x_target‖²: the controls cost
nothing, so the time a plan needs can be carried by a few of its N steps and the others left at τ ≈ 0 —
the plan from the paper's start does so with most of its 100 steps (tau_labels.md) — and on such a step
the controls act for no time, so its u is whatever the solver left, and which steps are the short ones need
not be determined by the task either. DAgger's labels are the first steps of such plans from the visited states; a learner that
regresses them (DAgger, BC) fits an average of splits and of arbitrary controls that no plan uses. A small
w_e (a smoothed expert, DAgger's expert_weights) prices the controls on every step and leaves few short
ones, but its τ_k still jump from step to step; at w_t/w_e = 1 they vary smoothly.

For each weighting this solves the car's task from the paper's start, replays the plan in the env at ∞
(its J scored by the minimum-time cost, the one DAgger's learner is evaluated on) and writes
tau_labels.json, tau_labels.md (total time, steps below 5 ms, steps with both controls on a bound, the
median change of τ from step to step) and tau_labels.png (τ_k against k).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# (name, env kwargs of the planner): the minimum-time task, the smoothed expert DAgger used, the headline ratio
WEIGHTINGS = (("w_t/w_e = inf (w_e = 0)", {"w_t_over_w_e": math.inf}),
              ("smoothed: w_e = 0.01, w_t = 1", {"w_e": 0.01, "w_t": 1.0}),
              ("w_t/w_e = 1", {"w_t_over_w_e": 1.0}))
SHORT_STEP = 0.005   # s: a step that carries almost none of the plan's time


def plan_steps(kwargs: dict, horizon: int | None = None) -> dict:
    """The planner's plan from the paper's start with the env kwargs `kwargs`: τ_k (N,), which steps have
    both controls on a bound, the plan's own J and its J replayed in the env at w_t/w_e = ∞."""
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.rl.dagger import expert_label

    extra = {} if horizon is None else {"horizon": horizon}
    env = gym.make("BODDP-Car-v0", **kwargs, **extra).unwrapped
    env.reset(seed=0)
    _, plan = expert_label(env, env.state, 0, env.x_target)
    at_bound = (np.isclose(plan.U, env._low[:-1], atol=1e-6) | np.isclose(plan.U, env._high[:-1], atol=1e-6)).all(axis=1)
    scorer = gym.make("BODDP-Car-v0", w_t_over_w_e=math.inf, **extra).unwrapped
    scorer.reset(seed=0)
    J_inf = 0.0
    for u, tau in zip(plan.U, plan.T):
        _, reward, *_ = scorer.step(np.clip(np.r_[u, tau], scorer._low, scorer._high))
        J_inf -= reward
    T = np.asarray(plan.T, dtype=float)
    return {"tau": T.tolist(), "both_on_bound": at_bound.tolist(), "J_plan": float(plan.cost), "J_at_inf": float(J_inf),
            "converged": bool(plan.converged), "total_time": float(T.sum()),
            "short_steps": int(np.sum(T < SHORT_STEP)), "steps_on_bound": int(at_bound.sum()),
            "tau_step_change_median": float(np.median(np.abs(np.diff(T))))}


def table(rows: dict) -> str:
    lines = ["The car's plan from the paper's start under three weightings (`python experiments/tau_labels.py`), "
             f"its J replayed in the env at w_t/w_e = ∞ and how its {len(next(iter(rows.values()))['tau'])} step "
             f"durations are spread (short: τ < {1000 * SHORT_STEP:g} ms):", "",
             "| planner's weights | J scored at ∞ | total time [s] | short steps | steps with both controls on a "
             "bound | median \\|τ_k+1 − τ_k\\| [ms] | converged |", "|---|---:|---:|---:|---:|---:|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['J_at_inf']:.4f} | {r['total_time']:.3f} | {r['short_steps']} | "
                     f"{r['steps_on_bound']} | {1000 * r['tau_step_change_median']:.2f} | "
                     f"{'yes' if r['converged'] else 'no'} |")
    return "\n".join(lines) + "\n"


def figure(rows: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planners.plotting import save_figure

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for (name, r), color in zip(rows.items(), ("C3", "C1", "C0")):
        tau = 1000 * np.asarray(r["tau"])
        ax.step(np.arange(len(tau)), tau, where="post", color=color, lw=1.4,
                label=f"{name}: J at ∞ {r['J_at_inf']:.3f}, {r['short_steps']} short steps")
    ax.set_xlabel("step k")
    ax.set_ylabel("τ_k [ms]")
    ax.set_title("The car's plan from the paper's start: each step's duration τ_k", fontsize=9)
    ax.legend(fontsize=8, loc="upper center")
    save_figure(fig, path)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/dagger/tau_labels"))
    parser.add_argument("--horizon", type=int, default=None, help="N (default the task's 100; the tests use less)")
    args = parser.parse_args(argv)
    if args.horizon is not None and args.horizon < 2:
        parser.error(f"--horizon must be >= 2, got {args.horizon}")
    rows = {name: plan_steps(kwargs, args.horizon) for name, kwargs in WEIGHTINGS}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "tau_labels.json").write_text(json.dumps(rows, indent=1))
    (args.out / "tau_labels.md").write_text(table(rows))
    figure(rows, args.out / "tau_labels.png")
    print((args.out / "tau_labels.md").read_text())
    return rows


if __name__ == "__main__":
    main()
