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
    from benchmarks.zoo import SYSTEMS
    from bo_ddp_gym.models import make_model
    from bo_ddp_gym.tasks import make_task

    spec, params, pairs = SYSTEMS[system]
    fields = {} if pairs[case] is None else {"x_start": pairs[case][0], "x_target": pairs[case][1]}
    return make_task(make_model(spec, **params), w_t_over_w_e=math.inf, horizon=horizon, tau_max=10.0 / horizon,
                     **fields)


def physical_cost(problem, U: np.ndarray, T: np.ndarray, substeps: int = 16) -> tuple[float, float]:
    """(J, ‖x̃_N − x_target‖) of eq. (9) with x̃ the rollout of U, T with every step split in `substeps`:
    the cost the plan really has when its controls are played on the (near-)exact flow."""
    t = problem.task
    U, T = np.asarray(U, dtype=np.float64), np.asarray(T, dtype=np.float64)
    fine = problem.flow.rollout(t.x_start, np.repeat(U, substeps, axis=0), np.repeat(T / substeps, substeps))
    X = fine[::substeps]   # the states at the plan's step boundaries; X[-1] = fine[-1]
    return float(t.total_cost(X, U, T)), float(np.linalg.norm(X[-1] - t.x_target))


def _record(problem, U, T, J: float, **extra) -> dict:
    from planners.optimality import integration_error

    phys, err = physical_cost(problem, U, T)
    return dict(J=J, integration_error=integration_error(problem, U, T), J_physical=phys,
                terminal_error_physical=err, **extra)


def run_case(system: str, case: str, horizon: int, wall: float) -> dict:
    from benchmarks.zoo import GUESSES, _guess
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
    ok = {k: v for k, v in row["nlp"].items() if v["terminal_error"] < 0.05 and math.isfinite(v["J"])} or row["nlp"]
    row["nlp_best"] = min(ok, key=lambda k: ok[k]["J"] if math.isfinite(ok[k]["J"]) else math.inf)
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
