"""Ablations of the solver's additions to the paper, on the paper's car (cold start, N = 100).

    python benchmarks/ablations.py [--out results/car]

reseed: the zero-step Hamiltonian reseeding (`reseed_zero_steps`) on and off at the finite ratios with
zero steps, against the NLP optima committed in results/car/solve.json. Writes ablations.json.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from planners import car_problem, solve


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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/car"))
    args = parser.parse_args(argv)
    nlp = {row["ratio"]: row["nlp"]["J"] for row in json.loads((args.out / "solve.json").read_text())
           if not math.isinf(row["ratio"])}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ablations.json").write_text(json.dumps({"reseed": reseed(nlp)}, indent=1))
    print(f"wrote {args.out / 'ablations.json'}")


if __name__ == "__main__":
    main()
