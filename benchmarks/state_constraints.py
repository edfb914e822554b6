"""General state constraints g(x) ≥ 0 against IPOPT, and the planner policy's safety margin under noise (issue 15).

    python benchmarks/state_constraints.py [--reps 3] [--seeds 10] [--out results/obstacles] [--quick]

Part 1: the car at w_t/w_e = 1 under constraints given as sympy expressions of its states (tasks.StateConstraint):
a parabola the unconstrained path crosses along an arc, a half-plane through the start, a speed limit,
and the first default circle written as an expression (which must give the Obstacle's plan). BO-DDP from
its defaults (planners.constrained.solve_constrained) against the better of two IPOPT solves of the same NLP
(default guess, BO-DDP's plan), as benchmarks/obstacles.py does for balls.

Part 2: BODDPPolicy on BODDP-CarObstacles-v0 with process noise, feedback and real-time MPC, planning with
the balls grown by `obstacle_margin` ∈ MARGINS: collisions and median J over `--seeds` noise seeds (common
random numbers across margins).

Writes state_constraints.json/.md and margin.json/.md into --out.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

CONSTRAINTS = [("parabola x ≥ 0.15y² − 0.05", "x - 0.15*y**2 + 0.05"),
               ("half-plane x ≥ 0.2y", "x - 0.2*y"),
               ("speed v ≤ 0.8", "0.8 - v"),
               ("circle 1 as an expression", "(x - 0.126)**2 + (y - 1.307)**2 - 0.2**2")]
MARGINS = [0.0, 0.02, 0.05]
SIGMAS = [0.0, 0.01]
MODES = [("feedback", False), ("mpc", True)]
FEASIBILITY = 1e-6


def constraint_case(label: str, expr: str, reps: int, with_nlp: bool) -> dict:
    from planners.constrained import solve_constrained
    from planners.problem import car_problem
    from planners.solver import solve

    p = car_problem(1.0, obstacles=[expr])
    free = solve(car_problem(1.0))
    times, plan = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        plan = solve_constrained(p)
        times.append(time.perf_counter() - t0)
    row = {"label": label, "expression": expr, "free_J": free.cost,
           "free_min_g": float(p.task.clearances(free.X[1:]).min()),
           "J": plan.cost, "violation": plan.violation, "converged": plan.converged, "outer": len(plan.outer),
           "iterations": plan.iterations, "time_s": float(np.median(times))}
    if with_nlp:
        from planners.nlp import solve_nlp

        runs = [solve_nlp(p.task), solve_nlp(p.task, U0=plan.U, T0=plan.T)]
        ok = [r for r in runs if r.success and p.task.clearances(r.X[1:]).min() >= -FEASIBILITY]
        if ok:
            best = min(ok, key=lambda r: r.cost)
            row["nlp_J"], row["gap"] = best.cost, plan.cost / best.cost - 1
    return row


def margin_case(sigma: float, mode: str, real_time: bool, margin: float, seeds: int) -> dict:
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    env = gym.make("BODDP-CarObstacles-v0", noise=sigma)
    policy = BODDPPolicy(env, mode=mode, real_time=real_time, obstacle_margin=margin)
    J, collisions, closest = [], 0, []
    task = env.unwrapped.task
    for s in range(seeds):
        policy.reset()
        tr = rollout(env, policy, seed=s)
        J.append(-tr.episode_return)
        collisions += int(any(info.get("collision", False) for info in tr.infos))
        closest.append(min(float(np.min(np.linalg.norm(tr.states[1:, list(o.indices)] - np.array(o.center), axis=1)
                                        - o.radius)) for o in task.obstacles))
    return {"sigma": sigma, "mode": mode + (" (real-time)" if real_time else ""), "margin": margin, "seeds": seeds,
            "collisions": collisions, "J_median": float(np.median(J)), "J": J, "min_distance": float(np.median(closest))}


def write(result: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "state_constraints.json").write_text(json.dumps(result["constraints"], indent=1))
    lines = [f"Measured {result['date']} (`python benchmarks/state_constraints.py`), one thread: the car at w_t/w_e = 1 "
             f"with one state constraint g(x) ≥ 0 given as a sympy expression, BO-DDP from its defaults (median of "
             f"{result['reps']} solves) against the better of two IPOPT solves of the same NLP.", "",
             "| constraint g(x) ≥ 0 | unconstrained J (min g) | BO-DDP J | IPOPT J | gap | violation | outer / inner it | time [s] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["constraints"]:
        nlp = f"{r['nlp_J']:.6g}" if "nlp_J" in r else "—"
        gap = f"{100 * r['gap']:+.4f} %" if "gap" in r else "—"
        lines.append(f"| {r['label']}: `{r['expression']}` | {r['free_J']:.6g} ({r['free_min_g']:.3f}) | {r['J']:.6g} | "
                     f"{nlp} | {gap} | {r['violation']:.1e} | {r['outer']} / {r['iterations']} | {r['time_s']:.2f} |")
    (out / "state_constraints.md").write_text("\n".join(lines) + "\n")
    (out / "margin.json").write_text(json.dumps(result["margin"], indent=1))
    lines = [f"Measured {result['date']} (`python benchmarks/state_constraints.py`): BODDPPolicy on BODDP-CarObstacles-v0, "
             f"{result['seeds']} noise seeds per row (the same seeds in every row), balls grown by `obstacle_margin` "
             "in the plans (the env checks the true radii). min distance: median over episodes of the closest approach "
             "of a step state to an obstacle's surface.", "",
             "| noise σ | mode | margin [m] | collisions | median J | min distance [m] |", "|---:|---|---:|---:|---:|---:|"]
    for r in result["margin"]:
        lines.append(f"| {r['sigma']:g} | {r['mode']} | {r['margin']:g} | {r['collisions']} / {r['seeds']} | "
                     f"{r['J_median']:.4g} | {r['min_distance']:.3f} |")
    (out / "margin.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--no-nlp", action="store_true")
    parser.add_argument("--quick", action="store_true", help="one constraint, two seeds, σ = 0.01 feedback (the tests)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "obstacles")
    args = parser.parse_args(argv)
    from planners.nlp import available

    with_nlp = available() and not args.no_nlp
    rows = []
    for label, expr in (CONSTRAINTS[2:3] if args.quick else CONSTRAINTS):
        rows.append(constraint_case(label, expr, args.reps, with_nlp))
        r = rows[-1]
        print(f"{label}: J {r['J']:.6g}" + (f", IPOPT {r['nlp_J']:.6g} ({100 * r['gap']:+.4f} %)" if "gap" in r else "")
              + f", violation {r['violation']:.1e}, {r['iterations']} it, {r['time_s']:.2f} s", flush=True)
    margin = []
    for sigma in ([0.01] if args.quick else SIGMAS):
        for mode, real_time in (MODES[:1] if args.quick else MODES):
            for m in MARGINS:
                margin.append(margin_case(sigma, mode, real_time, m, args.seeds))
                r = margin[-1]
                print(f"σ {sigma:g} {r['mode']} margin {m:g}: {r['collisions']}/{r['seeds']} collisions, "
                      f"median J {r['J_median']:.4g}", flush=True)
    result = {"date": time.strftime("%Y-%m-%d"), "reps": args.reps, "seeds": args.seeds, "constraints": rows,
              "margin": margin}
    write(result, args.out)
    return result


if __name__ == "__main__":
    main()
