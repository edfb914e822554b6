"""How long a Taylor step may be: the plans' integration error against N at a fixed 10 s budget.

    python benchmarks/discretization.py [--out results/zoo]

For the package's car, quadcopter and cart-pole and the zoo's pendulum at w_t/w_e = 1 (the quadcopter at
199): N ∈ {100, 200, 400} with τ_max = 10 s / N, order 4, solver defaults. The integration error is
`SolveResult.integration_error` (the plan's end state against its steps split in 16, which matches an
adaptive RK45 of the vector field). Writes discretization.json and .md.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "zoo")
    parser.add_argument("--horizons", nargs="+", type=int, default=[100, 200, 400])
    args = parser.parse_args(argv)
    from benchmarks.systems.pendulum import Pendulum
    from bo_ddp_gym import TaylorFlow
    from bo_ddp_gym.tasks import car_task, cartpole_task, make_task, quadcopter_task
    from planners import Problem, solve

    cases = {"car": lambda **kw: car_task(1.0, **kw), "quadcopter": lambda **kw: quadcopter_task(199.0, **kw),
             "cartpole": lambda **kw: cartpole_task(1.0, **kw), "pendulum": lambda **kw: make_task(Pendulum(), 1.0, **kw)}
    rows, flows = [], {}
    for name, make in cases.items():
        for N in args.horizons:
            task = make(horizon=N, tau_max=10.0 / N)
            flows.setdefault(name, TaylorFlow(task.model, order=4))
            plan = solve(Problem(task, flows[name]))
            rows.append({"system": name, "horizon": N, "tau_max": 10.0 / N, "J": plan.cost, "converged": plan.converged,
                         "terminal_error": plan.terminal_error, "integration_error": plan.integration_error})
            print(rows[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "discretization.json").write_text(json.dumps(rows, indent=1))
    lines = ["| system | " + " | ".join(f"N = {n} (τ_max = {1e3 * 10 / n:g} ms)" for n in args.horizons) + " |",
             "|---" * (len(args.horizons) + 1) + "|"]
    for name in cases:
        cells = [f"J {r['J']:.5g}, integration error {r['integration_error']:.2g}" for r in rows if r["system"] == name]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    (args.out / "discretization.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return rows


if __name__ == "__main__":
    main()
