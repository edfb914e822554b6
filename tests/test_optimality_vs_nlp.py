"""BO-DDP against independent optima: IPOPT on the same discretized problem (planners/nlp.py, CasADi's own
derivatives), at the README's gap targets; and the w_e = 0 stopping test (issue 12.3, 12.5)."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from planners import car_problem, quadcopter_problem, solve
from planners.optimality import descent_probe

pytest.importorskip("casadi", reason="the `nlp` extra (casadi) is not installed")
from planners.nlp import solve_nlp  # noqa: E402

RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.mark.parametrize("ratio", [0.0, 0.33, 1.0, 3.0, math.inf])
def test_car_reaches_the_ipopt_optimum_at_every_ratio_of_table_ii(ratio):
    problem = car_problem(ratio)
    plan = solve(problem, U0=np.zeros((100, 2)))
    nlp = min((solve_nlp(problem.task), solve_nlp(problem.task, U0=plan.U, T0=plan.T)), key=lambda r: r.cost)
    assert nlp.success, nlp.status
    gap = plan.cost / nlp.cost - 1
    # README targets: within 1e-8 at the finite ratios (measured ≤ 3e-9), within 0.1 % at ∞ (measured 3e-5)
    assert gap <= (1e-3 if math.isinf(ratio) else 1e-8), gap
    assert plan.converged, plan.reason


def test_quadcopter_reaches_the_ipopt_optimum_at_ratio_0():
    problem = quadcopter_problem(0.0)
    plan = solve(problem, warm_start=True)
    nlp = solve_nlp(problem.task, U0=plan.U, T0=plan.T, max_wall_time=60)
    assert plan.converged and plan.cost <= nlp.cost * (1 + 1e-8)  # README: at or below the best NLP point


def test_minimum_time_plans_stop_converged_at_or_below_the_committed_ipopt_optima():
    """w_e = 0: the polish after the interior-point stages stops on the stall-and-probe test (not the
    iteration cap), at or below IPOPT's optimum from results/ (quadcopter: its NLP takes minutes)."""
    car = solve(car_problem(math.inf), U0=np.zeros((100, 2)))
    quad = solve(quadcopter_problem(math.inf), warm_start=True)
    nlp = {row["system"]: row["nlp"]["J"] for name in ("car", "quad")
           for row in json.loads((RESULTS / name / "solve.json").read_text()) if math.isinf(row["ratio"])}
    for plan in (car, quad):
        assert plan.converged and plan.reason.startswith("stalled at a first-order minimum"), plan.reason
    assert car.cost / nlp["car"] - 1 < 1e-3        # the 0.1 % target (measured 3e-5)
    assert quad.cost <= nlp["quadcopter"]          # measured 0.04 % below


def test_the_descent_probe_tells_a_stall_at_the_optimum_from_a_stuck_plan():
    problem = quadcopter_problem(math.inf)
    good = solve(problem, warm_start=True, tau_starts=())
    stuck = solve(problem, warm_start=True, barrier="off", tau_starts=())   # one start each  # the box-QP iterations alone: ~8 % above
    assert stuck.cost > 1.03 * good.cost
    default_tol = 5e-6
    assert descent_probe(problem, good.U, good.T, good.X) < default_tol < descent_probe(problem, stuck.U, stuck.T, stuck.X)
