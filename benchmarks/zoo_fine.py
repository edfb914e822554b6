"""The zoo's minimum-time misses on a finer discretization: is the gap to IPOPT the solver's or the Taylor step's?

    python benchmarks/zoo_fine.py [--cases planar_quadrotor:A ...] [--horizons 100 400] [--nlp-wall 300]
                                  [--out results/zoo]

At w_t/w_e = ∞ the zoo's planar quadrotor and two-link arm end 30-90 % above IPOPT's optimum, and IPOPT's
plans there have a large integration error (they put the time into a few long Taylor steps). This keeps the
10 s budget on N = 100 and 400 steps (τ_max = 10 s / N) and solves each case with BO-DDP's defaults and with
IPOPT from the zoo's three guesses (`benchmarks.zoo.GUESSES`), reporting for every plan its J, its
integration error (`planners.optimality.integration_error`) and its physical J: eq. (9) with the end state
taken from the same controls rolled out with every step split in 16. If IPOPT's optimum at N = 400 is
physical (small integration error) and still well below BO-DDP's, the miss is the solver's, not the
discretization's. Writes zoo_fine.json and zoo_fine.md.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

CASES = ["planar_quadrotor:A", "planar_quadrotor:B", "two_link_arm:A", "two_link_arm:B"]


def fine_task(system: str, case: str, horizon: int):
    """The zoo's case at w_t/w_e = ∞ with the 10 s budget on `horizon` steps (τ₀, trust region follow τ_max)."""
    from benchmarks.zoo import make_case

    return make_case(system, math.inf, case, horizon=horizon, tau_max=10.0 / horizon)


def physical_cost(problem, U: np.ndarray, T: np.ndarray, substeps: int = 16,
                  fine: np.ndarray | None = None) -> tuple[float, float]:
    """(J, ‖x̃_N − x_target‖) of eq. (9) with x̃ the rollout of U, T with every step split in `substeps`
    (planners.optimality.substepped_rollout, or `fine` if given): the cost the plan really has on the
    (near-)exact flow."""
    from planners.optimality import substepped_rollout

    t = problem.task
    X = substepped_rollout(problem, U, T, substeps) if fine is None else fine
    return float(t.total_cost(X, U, T)), float(np.linalg.norm(X[-1] - t.x_target))


def _record(problem, U, T, J: float, **extra) -> dict:
    """J, the integration error (planners.optimality.integration_error) and the physical J of one plan, from one
    sub-stepped rollout."""
    from planners.optimality import substepped_rollout

    fine = substepped_rollout(problem, U, T)
    phys, err = physical_cost(problem, U, T, fine=fine)
    coarse_end = problem.flow.rollout(problem.task.x_start, U, T)[-1]
    return dict(J=J, integration_error=float(np.linalg.norm(fine[-1] - coarse_end)), J_physical=phys,
                terminal_error_physical=err, **extra)


def run_case(system: str, case: str, horizon: int, wall: float) -> dict:
    from benchmarks.zoo import GUESSES, _guess, best_nlp
    from planners import Problem, solve
    from planners.nlp import solve_nlp

    task = fine_task(system, case, horizon)
    problem = Problem.from_task(task)
    plan = solve(problem)
    row = {"system": system, "case": case, "horizon": horizon, "tau_max": task.tau_max,
           "bo_ddp": _record(problem, plan.U, plan.T, plan.cost, iterations=plan.iterations,
                             converged=plan.converged, time=plan.time, nonzero_steps=int(np.sum(plan.T > 0))),
           "nlp": {}}
    for name in GUESSES:
        U0, T0 = _guess(task, name, plan)
        r = solve_nlp(task, U0=U0, T0=T0, max_wall_time=wall)
        row["nlp"][name] = _record(problem, r.U, r.T, r.cost, status=r.status, time=r.time,
                                   terminal_error=r.terminal_error, nonzero_steps=int(np.sum(r.T > 1e-6)))
    row["nlp_best"] = best_nlp(row["nlp"])[0]   # the zoo's rule: lowest J among those reaching the target
    return row


def table(rows: list[dict]) -> str:
    lines = ["| system | case | N | BO-DDP J (physical) | integration error | converged | IPOPT J (physical) | "
             "integration error | gap to IPOPT | physical gap |", "|---" * 10 + "|"]
    for r in rows:
        b, q = r["bo_ddp"], r["nlp"][r["nlp_best"]]
        lines.append(f"| {r['system']} | {r['case']} | {r['horizon']} | {b['J']:.4g} ({b['J_physical']:.4g}) | "
                     f"{b['integration_error']:.1g} | {'yes' if b['converged'] else 'no'} | {q['J']:.4g} "
                     f"({q['J_physical']:.4g}) | {q['integration_error']:.1g} | {100 * (b['J'] / q['J'] - 1):+.1f} % | "
                     f"{100 * (b['J_physical'] / q['J_physical'] - 1):+.1f} % |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=CASES, help="system:case pairs of benchmarks/zoo.py")
    parser.add_argument("--horizons", nargs="+", type=int, default=[100, 400])
    parser.add_argument("--nlp-wall", type=float, default=300.0, help="IPOPT wall-clock limit per guess (s)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "zoo")
    args = parser.parse_args(argv)
    from benchmarks.zoo import SYSTEMS

    rows = []
    for spec in args.cases:
        system, _, case = spec.partition(":")
        if system not in SYSTEMS or case not in SYSTEMS[system][2]:
            parser.error(f"unknown case {spec!r}: use system:case with a system of benchmarks/zoo.py and A or B")
        for N in args.horizons:
            rows.append(run_case(system, case, N, args.nlp_wall))
            b, q = rows[-1]["bo_ddp"], rows[-1]["nlp"][rows[-1]["nlp_best"]]
            print(f"{system} {case} N={N}: BO-DDP J {b['J']:.5g} (physical {b['J_physical']:.5g}), "
                  f"IPOPT J {q['J']:.5g} (physical {q['J_physical']:.5g})", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "zoo_fine.json").write_text(json.dumps(rows, indent=1))
    (args.out / "zoo_fine.md").write_text(table(rows))
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
