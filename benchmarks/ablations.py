"""Ablations of the solver's additions to the paper, measured side by side in one run.

    python benchmarks/ablations.py [--out results]

reseed: the zero-step Hamiltonian reseeding (`reseed_zero_steps`) on and off on the paper's car (cold
start, N = 100) at the finite ratios with zero steps, against the NLP optima in results/car/solve.json.
stopping: the w_e = 0 cases (car and quadcopter at ∞) with the stall-and-probe stopping test of the
polish (the default) and without it (the 50-iteration polish cap of 2026-12-16 morning), timed
round-robin. Writes ablations.json.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from planners import car_problem, quadcopter_problem, solve


def reseed(nlp: dict, ratios=(0.33, 1.0, 3.0)) -> list[dict]:
    rows = []
    for ratio in ratios:
        problem = car_problem(ratio)
        U0 = np.zeros((problem.task.horizon, problem.task.m))
        runs = {name: solve(problem, U0=U0, reseed_zero_steps=flag) for name, flag in (("with", True), ("without", False))}
        rows.append({"ratio": ratio, "nlp_J": nlp[ratio],
                     **{name: {"J": r.cost, "iterations": r.iterations, "converged": r.converged,
                               "zero_steps": int(np.sum(r.T == 0)), "solve_time_s": r.solve_time_s,
                               "interior_point_fallback": bool(r.stages), "reason": r.reason}
                        for name, r in runs.items()}})
        print(f"ratio {ratio}: with {runs['with'].iterations} it, without {runs['without'].iterations} it")
    return rows


def stopping(nlp: dict, reps: int = 5) -> list[dict]:
    variants = {"stall test (default)": {}, "50-iteration polish cap": {"tol_stall": 0.0, "barrier_polish_iter": 50}}
    cases = [("car", car_problem(math.inf), {"U0": np.zeros((100, 2))}),
             ("quadcopter", quadcopter_problem(math.inf), {"warm_start": True})]
    rows = []
    for system, problem, kw in cases:
        times: dict = {v: [] for v in variants}
        last: dict = {}
        for _ in range(reps):  # round-robin, so that a noisy neighbour slows both alike
            for name, options in variants.items():
                last[name] = solve(problem, **kw, **options)
                times[name].append(last[name].solve_time_s)
        for name, r in last.items():
            rows.append({"system": system, "variant": name, "J": r.cost, "gap": r.cost / nlp[system] - 1,
                         "iterations": r.iterations, "converged": r.converged, "reason": r.reason,
                         "solve_time_s": float(np.median(times[name])), "reps": reps})
            print(f"{system} ∞, {name}: J {r.cost:.8g} it {r.iterations} {np.median(times[name]):.3f} s")
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    runs = {name: json.loads((args.out / folder / "solve.json").read_text()) for name, folder in
            (("car", "car"), ("quadcopter", "quad"))}
    car_nlp = {row["ratio"]: row["nlp"]["J"] for row in runs["car"]}
    inf_nlp = {name: next(r["nlp"]["J"] for r in rows if math.isinf(r["ratio"])) for name, rows in runs.items()}
    solve(car_problem(1.0), max_iter=2)  # load the compiled kernels before timing
    out = {"reseed": reseed(car_nlp), "stopping": stopping(inf_nlp)}
    (args.out / "ablations.json").write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out / 'ablations.json'}")


if __name__ == "__main__":
    main()
