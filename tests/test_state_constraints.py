"""General state constraints g(x) ≥ 0 given as sympy expressions (issue 15): parsing, derivatives, BO-DDP
against IPOPT under the same constraint, the envs and the CLI."""
from __future__ import annotations

import pickle

import numpy as np
import pytest
import sympy

from bo_ddp_gym.models import Car
from bo_ddp_gym.tasks import StateConstraint, car_task
from planners.constrained import solve_constrained
from planners.problem import car_problem
from planners.solver import solve

PARABOLA = "x - 0.15*y**2 + 0.05"   # binds along an arc of the car's unconstrained w_t/w_e = 1 path
SPEED = "0.8 - v"                   # a speed limit: the unconstrained plan reaches v = 1.29


def test_expressions_are_read_by_state_name_and_bad_ones_are_clear_errors():
    car = Car()
    g = StateConstraint.of(car, PARABOLA)
    x, y = car.x_sym[0], car.x_sym[1]
    assert g == StateConstraint.of(car, x - sympy.Float(0.15) * y ** 2 + sympy.Float(0.05))   # equal by expression
    assert g != StateConstraint.of(car, x - sympy.Float(0.16) * y ** 2 + sympy.Float(0.05))
    assert g == pickle.loads(pickle.dumps(g))
    np.testing.assert_allclose(g.clearance(np.array([[1.0, 2.0, 0, 0], [0.0, 0.0, 0, 0]])), [0.45, 0.05])
    task = car_task(1.0, obstacles=[PARABOLA, (5.0, 5.0, 0.2)])
    assert isinstance(task.obstacles[0], StateConstraint) and task.clearances(task.x_start[None]).shape == (1, 2)
    with pytest.raises(ValueError, match=r"symbols \['z'\] are not states"):
        car_task(1.0, obstacles=["x - z"])
    with pytest.raises(ValueError, match="sympy expression of the states"):
        car_task(1.0, obstacles=["x +* 2"])


def test_the_gradient_and_hessian_match_finite_differences():
    g = StateConstraint.of(Car(), "x*sin(phi) - 0.3*y**2*v + exp(0.1*v)")
    rng = np.random.default_rng(0)
    X = rng.normal(size=(5, 4))
    h = 1e-6
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        np.testing.assert_allclose(g.gradient(X)[:, i], (g.clearance(X + e) - g.clearance(X - e)) / (2 * h), rtol=1e-6,
                                   atol=1e-8)
        np.testing.assert_allclose(g.hessian(X)[:, :, i], (g.gradient(X + e) - g.gradient(X - e)) / (2 * h), rtol=1e-5,
                                   atol=1e-7)


def test_a_ball_written_as_an_expression_gives_the_balls_plan():
    ball = solve_constrained(car_problem(1.0, obstacles=[(0.126, 1.307, 0.2)]))
    expr = solve_constrained(car_problem(1.0, obstacles=["(x - 0.126)**2 + (y - 1.307)**2 - 0.04"]))
    assert ball.converged and expr.converged
    assert expr.cost == pytest.approx(ball.cost, rel=1e-6)
    np.testing.assert_allclose(expr.X, ball.X, atol=1e-3)


@pytest.mark.parametrize("constraint", [PARABOLA, SPEED])
def test_binding_state_constraints_hold_and_match_ipopt(constraint):
    pytest.importorskip("casadi", reason="the NLP reference needs the nlp extra")
    from planners.nlp import solve_nlp

    free = solve(car_problem(1.0))
    problem = car_problem(1.0, obstacles=[constraint])
    assert problem.task.clearances(free.X[1:]).min() < -0.05          # the unconstrained plan violates it
    r = solve_constrained(problem)
    assert r.converged and r.violation <= 1e-6 and r.iterations < 1000
    assert problem.task.clearances(r.X[1:]).min() >= -1e-6
    nlp = [n for n in (solve_nlp(problem.task), solve_nlp(problem.task, U0=r.U, T0=r.T)) if n.success]
    best = min(nlp, key=lambda n: n.cost)
    assert problem.task.clearances(best.X[1:]).min() >= -1e-6
    assert best.cost * (1 - 1e-4) <= r.cost <= best.cost * (1 + 1e-3)


def test_the_env_ends_an_episode_that_violates_a_state_constraint():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    free = solve(car_problem(1.0))
    env = gym.make("BODDP-Car-v0", obstacles=[SPEED])
    env.reset(seed=0)
    for k in range(100):
        _, reward, terminated, _, info = env.step(np.r_[free.U[k], free.T[k]])
        if terminated:
            break
    assert info["collision"] and k < 99 and info["state"][3] > 0.8 and reward < -1e4


def test_the_cli_takes_state_constraints(tmp_path, capsys):
    from planners.cli import main

    import json

    assert main(["plan", "car", "--constraint", SPEED, "--json", str(tmp_path / "p.json")]) == 0
    assert "constraints     1" in capsys.readouterr().out
    out = json.loads((tmp_path / "p.json").read_text())
    assert out["constraints"] == ["0.8 - v >= 0"] and out["violation"] <= 1e-6 and max(x[3] for x in out["x"]) <= 0.8 + 1e-6
    assert main(["plan", "car", "--constraint", "x - q"]) == 2
    assert "not states of the model" in capsys.readouterr().err


def test_the_state_constraint_benchmark_writes_its_tables(tmp_path):
    from benchmarks import state_constraints

    result = state_constraints.main(["--quick", "--reps", "1", "--seeds", "2", "--out", str(tmp_path)])
    row = result["constraints"][0]
    assert row["converged"] and row["violation"] <= 1e-6 and row["free_min_g"] < 0
    assert [m["margin"] for m in result["margin"]] == state_constraints.MARGINS
    assert result["margin"][-1]["min_distance"] > result["margin"][0]["min_distance"]
    assert "| speed v ≤ 0.8: `0.8 - v` |" in (tmp_path / "state_constraints.md").read_text()
    assert "collisions" in (tmp_path / "margin.md").read_text()
