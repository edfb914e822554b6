"""The generality benchmarks run and write well-formed artefacts (issue 19); the committed results are
what the docs quote (tests/test_blocks.py checks the blocks against them)."""
from __future__ import annotations

import json
import math

import pytest


def test_zoo_runs_a_case_against_ipopt_and_pontryagin(tmp_path):
    pytest.importorskip("casadi", reason="the `nlp` extra is not installed")
    from benchmarks import zoo

    out = tmp_path / "zoo"
    result = zoo.main(["--systems", "double_integrator", "--ratios", "inf", "--cases", "A", "--out", str(out)])
    (row,) = result["rows"]
    assert row["bang_bang_time"] == pytest.approx(2.0)
    assert row["bo_ddp"]["time"] == pytest.approx(2.0, abs=1e-3) and zoo.targets_met(row)
    cached = json.loads((out / "nlp" / "double_integrator-inf-A.json").read_text())
    assert set(cached) == {"default", "offset", "from_plan"} and cached["from_plan"]["plan"]
    assert "integration_error" in row["nlp"] and row["bo_ddp"]["integration_error"] < 1e-3
    text = (out / "zoo.md").read_text()
    assert "1 of 1 cases meet the target" in text and "Pontryagin 2.0000 s" in text
    assert (out / "gaps.png").stat().st_size > 10_000
    # a second run reuses the solver-independent IPOPT solves and keeps rows of other systems
    zoo.main(["--systems", "pendulum", "--ratios", "3", "--cases", "A", "--out", str(out)])
    systems = [r["system"] for r in json.loads((out / "zoo.json").read_text())["rows"]]
    assert systems == ["pendulum", "double_integrator"]


def test_best_nlp_ignores_diverged_and_off_target_ipopt_runs():
    from benchmarks.zoo import best_nlp

    ref = {"default": {"J": math.nan, "terminal_error": math.nan}, "offset": {"J": 3.0, "terminal_error": 0.01},
           "from_plan": {"J": 1.0, "terminal_error": 0.5}}
    assert best_nlp(ref)[0] == "offset"     # NaN is no optimum; J = 1 missed the target
    assert best_nlp({"default": {"J": math.nan, "terminal_error": math.nan}})[0] == "default"


def test_horizon_scaling_benchmark_writes_its_table(tmp_path):
    from benchmarks import horizon

    rows = horizon.main(["--systems", "car", "--horizons", "50", "100", "--ratios", "1", "--out", str(tmp_path)])
    assert [r["horizon"] for r in rows] == [50, 100] and all(r["converged"] for r in rows)
    task_J = {r["horizon"]: r["J"] for r in rows}
    assert task_J[100] <= task_J[50] * 1.001    # a finer grid over the same 10 s does not cost more
    text = (tmp_path / "horizon.md").read_text()
    assert "| 1 | " in text and "N = 100" in text and (tmp_path / "horizon.png").exists()


def test_fine_discretization_benchmark_compares_physical_costs(tmp_path):
    pytest.importorskip("casadi", reason="the `nlp` extra is not installed")
    from benchmarks import zoo_fine

    (row,) = zoo_fine.main(["--cases", "double_integrator:A", "--horizons", "40", "--out", str(tmp_path)])
    assert row["tau_max"] == pytest.approx(0.25)
    b, q = row["bo_ddp"], row["nlp"][row["nlp_best"]]
    assert b["time"] == pytest.approx(2.0, abs=2e-3) and q["J"] == pytest.approx(b["J"], rel=1e-3)
    # ẍ = u is integrated exactly by a 4th-order Taylor step: the physical J is the plan's J
    assert b["J_physical"] == pytest.approx(b["J"], rel=1e-9) and b["integration_error"] < 1e-9
    assert "| double_integrator | A | 40 |" in (tmp_path / "zoo_fine.md").read_text()


def test_physical_cost_sees_the_taylor_truncation_of_long_steps():
    import numpy as np

    from benchmarks.zoo import make_case
    from benchmarks.zoo_fine import physical_cost
    from planners import Problem

    problem = Problem.from_task(make_case("pendulum", 1.0, "A"))   # τ_max = 0.1 s: too long for a swing
    task = problem.task
    U = np.full((task.horizon, task.m), task.u_upper)
    for T, close in ((np.full(task.horizon, 0.1), False), (np.full(task.horizon, 1e-3), True)):
        X = problem.flow.rollout(task.x_start, U, T)
        J, (J_phys, _) = task.total_cost(X, U, T), physical_cost(problem, U, T)
        assert (abs(J_phys - J) < 1e-6 * J) == close

