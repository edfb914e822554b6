"""The NLP optimum (CasADi/IPOPT, direct multiple shooting) of any problem the planner accepts, and its
gap to BO-DDP on the same problem.

    python experiments/nlp_reference.py car --wt-we 1
    python experiments/nlp_reference.py quadcopter --wt-we 199 --horizon 60 --json out.json
"""
from __future__ import annotations

import argparse
import json
import math

from planners.nlp import solve_nlp
from planners.problem import PROBLEMS
from planners.solver import solve


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("system", choices=sorted(PROBLEMS))
    parser.add_argument("--wt-we", type=lambda s: math.inf if s == "inf" else float(s), default=1.0)
    parser.add_argument("--horizon", type=int, default=None)
    parser.add_argument("--order", type=int, default=4)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    overrides = {"horizon": args.horizon} if args.horizon else {}
    problem = PROBLEMS[args.system](args.wt_we, order=args.order, **overrides)
    plan = solve(problem, warm_start=args.system == "quadcopter")
    tries = {"default start": solve_nlp(problem.task, args.order),
             "BO-DDP start": solve_nlp(problem.task, args.order, U0=plan.U, T0=plan.T)}
    best_name = min(tries, key=lambda k: tries[k].cost if tries[k].success else math.inf)
    best = tries[best_name]
    print(f"BO-DDP      J = {plan.cost:.8g}  ({plan.iterations} it, {plan.solve_time_s:.2f} s)")
    for name, t in tries.items():
        print(f"NLP ({name:13s}) J = {t.cost:.8g}  {t.status}, {t.iterations} it, {t.solve_time_s:.2f} s")
    print(f"gap of BO-DDP to the best NLP point ({best_name}): {plan.cost / best.cost - 1:+.2e}")
    out = {"bo_ddp_J": plan.cost, "nlp_J": best.cost, "nlp_start": best_name, "gap": plan.cost / best.cost - 1,
           "nlp_energy": best.energy, "nlp_time": best.time}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
