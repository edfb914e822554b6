"""Real-time iterations for MPC (issue 16): planners.realtime against full solves, and the policy's real_time mode."""
from __future__ import annotations

import dataclasses
import json
import math

import gymnasium as gym
import numpy as np
import pytest

import bo_ddp_gym  # noqa: F401
from planners.policy import BODDPPolicy
from planners.problem import Problem, car_problem
from planners.realtime import real_time_iteration, shifted, warm_start_nominal
from planners.rollouts import rollout
from planners.solver import SolverOptions, solve


@pytest.fixture(scope="module")
def car_plan():
    """The car at w_t/w_e = 1 (N = 100) solved to convergence, and its problem."""
    problem = car_problem(1.0)
    plan = solve(problem, tau_starts=())
    assert plan.converged
    return problem, plan


def _replan_problem(problem: Problem, x: np.ndarray, shift: int) -> Problem:
    task = problem.task.replace(horizon=problem.task.horizon - shift, x_start=x)
    return Problem(task, problem.flow)


def test_a_replan_on_the_planned_state_stops_at_once_with_the_shifted_plan(car_plan):
    problem, plan = car_plan
    p = _replan_problem(problem, plan.X[1], 1)
    r = real_time_iteration(p, plan, shift=1, iterations=5)
    assert r.converged and r.iterations == 1 and "small expected reduction" in r.reason
    np.testing.assert_allclose(r.U, plan.U[1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.T, plan.T[1:], rtol=0, atol=1e-12)
    # the shifted plan's cost-to-go: J minus the first stage's cost
    first = problem.task.w_e * float(np.sum((plan.U[0] - problem.task.u_ref) ** 2)) * plan.T[0] + problem.task.w_t * plan.T[0]
    assert r.cost == pytest.approx(plan.cost - first, rel=1e-9)


def test_iterations_from_a_disturbed_state_reach_the_full_solve(car_plan):
    problem, plan = car_plan
    x = plan.X[10] + np.array([0.05, -0.04, 0.03, 0.02])
    p = _replan_problem(problem, x, 10)
    reference = solve(p, U0=plan.U[10:], T0=plan.T[10:], barrier="off")
    assert reference.converged
    for feedback in (True, False):
        costs = [real_time_iteration(p, plan, 10, i, feedback=feedback).cost for i in (1, 2, 5, 300)]
        assert all(a >= b - 1e-12 for a, b in zip(costs, costs[1:])), costs  # more iterations never end higher
        assert costs[-1] == pytest.approx(reference.cost, rel=1e-6)
    assert costs[0] > reference.cost * (1 + 1e-6)  # one iteration from the open-loop shift is not the optimum


def test_a_rejected_step_does_not_evaluate_the_derivatives_again(car_plan, monkeypatch):
    """Issue 16: a re-plan never re-evaluates the flow's derivatives at a nominal it already has them for."""
    problem, plan = car_plan
    x = plan.X[80] + np.array([0.15, -0.12, 0.09, 0.06])   # far enough off that the line search fails often
    p = _replan_problem(problem, x, 80)
    calls = []
    original = p.flow.derivatives

    def recording(X, U, T):
        calls.append(np.concatenate([np.ravel(X), np.ravel(U), np.ravel(T)]))
        return original(X, U, T)

    monkeypatch.setattr(p.flow, "derivatives", recording)
    r = real_time_iteration(p, plan, 80, 300)
    assert r.converged
    assert len(calls) < r.iterations   # some steps were rejected (μ raised, same nominal) ...
    assert all(not np.array_equal(a, b) for a, b in zip(calls, calls[1:]))   # ... and paid no new derivatives


def test_the_feedback_warm_start_corrects_a_disturbance_to_first_order(car_plan):
    problem, plan = car_plan
    x = plan.X[10] + np.array([0.02, -0.02, 0.01, 0.01])
    p = _replan_problem(problem, x, 10)
    optimum = solve(p, U0=plan.U[10:], T0=plan.T[10:], barrier="off").cost
    closed = problem.cost(*warm_start_nominal(p, plan, 10, feedback=True))
    open_ = problem.cost(*warm_start_nominal(p, plan, 10, feedback=False))
    assert optimum <= closed < open_
    assert closed - optimum < 0.2 * (open_ - optimum)  # first order: the gap shrinks by far more than half


def test_the_warm_start_falls_back_to_the_open_loop_replay_when_the_gains_make_it_worse(car_plan):
    problem, plan = car_plan
    x = plan.X[10] + np.array([0.02, -0.02, 0.01, 0.01])
    p = _replan_problem(problem, x, 10)
    replay = warm_start_nominal(p, plan, 10, feedback=False)
    wild = dataclasses.replace(plan, K=plan.K * 50.0)   # gains far from their nominal's: a worse closed loop
    closed_wild = warm_start_nominal(p, dataclasses.replace(wild, K=wild.K), 10, feedback=True)
    for a, b in zip(closed_wild, replay):
        np.testing.assert_array_equal(a, b)
    good = warm_start_nominal(p, plan, 10, feedback=True)
    assert problem.cost(*good) < problem.cost(*replay)   # with the plan's own gains the closed loop is kept


def test_one_real_time_iteration_per_replan_survives_the_noise_draw_that_once_derailed_it():
    # car, w_t/w_e = 1, σ = 0.01, noise seed 17: the closed-loop warm start at 23 steps left cost 2,099 (not
    # ~1.8) and the episode ended at J 32.9 before the warm start fell back to the open-loop replay
    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, noise=0.01)
    J_full = -rollout(env, BODDPPolicy(env, mode="mpc"), seed=17).episode_return
    J_rti = -rollout(env, BODDPPolicy(env, mode="mpc", real_time=True), seed=17).episode_return
    assert J_rti < 1.05 * J_full, (J_rti, J_full)


def test_the_compiled_and_numpy_passes_give_the_same_real_time_plan(car_plan):
    problem, plan = car_plan
    x = plan.X[5] + 0.01
    p = _replan_problem(problem, x, 5)
    a = real_time_iteration(p, plan, 5, 3)
    b = real_time_iteration(p, plan, 5, 3, options=SolverOptions(backend="numpy"))
    np.testing.assert_allclose(a.U, b.U, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.T, b.T, rtol=0, atol=1e-12)
    assert a.cost == pytest.approx(b.cost, rel=1e-10) and a.mu == b.mu


def test_mu_is_carried_from_plan_to_plan(car_plan):
    problem, plan = car_plan
    p = _replan_problem(problem, plan.X[10] + 0.03, 10)
    runs = {mu: real_time_iteration(p, dataclasses.replace(plan, mu=mu), 10, 1, feedback=False)
            for mu in (0.0, math.nan, 1e6)}
    assert np.abs(runs[0.0].U - runs[math.nan].U).max() > 1e-6   # μ = 0 carried, not mu_init = 1
    start = plan.U[10:]
    moved = {mu: np.abs(r.U - start).max() for mu, r in runs.items()}
    assert moved[1e6] < 0.5 * moved[0.0]                            # μ = 1e6 / 1.6 carried: a damped step
    assert runs[1e6].mu == 1e6 / 1.6                               # the μ its backward pass succeeded with
    assert math.isfinite(plan.mu)  # solve() records the μ its iterations ended with


def test_a_time_budget_stops_between_iterations_and_never_changes_what_they_compute(car_plan, monkeypatch):
    import planners.realtime as realtime

    problem, plan = car_plan
    p = _replan_problem(problem, plan.X[10] + np.array([0.1, -0.08, 0.06, 0.04]), 10)
    free = real_time_iteration(p, plan, 10, 4)
    assert free.iterations == 4 and not free.converged  # four iterations do not reach the optimum here
    # a clock that advances 1 s per reading: each iteration "takes" ≥ 1 s, so a budget of n + 0.5 s fits
    # the iterations that can end inside it, and the iterate after k iterations is the budget-free one's
    clock = iter(range(10 ** 6))
    monkeypatch.setattr(realtime.time, "perf_counter", lambda: float(next(clock)))
    capped = {b: real_time_iteration(p, plan, 10, 4, time_budget_s=b) for b in (0.5, 3.5, 4.5, 1e6)}
    monkeypatch.undo()
    assert capped[1e6].iterations == 4 and capped[1e6].cost == free.cost
    assert capped[0.5].iterations == 1 and "time budget 500 ms" in capped[0.5].reason  # the first always runs
    assert capped[0.5].cost == real_time_iteration(p, plan, 10, 1).cost
    assert capped[3.5].iterations == 1   # a second iteration could start in time but not end in it
    k = capped[4.5].iterations
    assert 1 < k < 4 and capped[4.5].cost == real_time_iteration(p, plan, 10, k).cost
    for bad in (0, -1.0, math.inf, math.nan, True, "1"):
        with pytest.raises(ValueError, match="time_budget_s must be a finite number of seconds > 0"):
            real_time_iteration(p, plan, 10, 1, time_budget_s=bad)


def test_bad_arguments_are_named(car_plan):
    problem, plan = car_plan
    p = _replan_problem(problem, plan.X[1], 1)
    with pytest.raises(ValueError, match="iterations must be an integer >= 1, got 0"):
        real_time_iteration(p, plan, 1, 0)
    with pytest.raises(ValueError, match="shift must be in"):
        shifted(plan, 100)
    with pytest.raises(ValueError, match="the problem has 99 steps but the plan shifted by 2 has 98 left"):
        real_time_iteration(p, plan, 2, 1)


def test_real_time_mpc_policy_reproduces_the_plan_without_noise_and_replans_every_step():
    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0)
    full = BODDPPolicy(env, mode="mpc")
    rti = BODDPPolicy(env, mode="mpc", real_time=True)
    assert rti.mpc_max_iter == 1 and full.mpc_max_iter == 20
    a, b = rollout(env, full, seed=0), rollout(env, rti, seed=0)
    assert -b.episode_return == pytest.approx(-a.episode_return, rel=1e-9)
    assert len(rti.planning_times) == env.unwrapped.task.horizon  # the cold plan and N − 1 re-plans


def test_real_time_mpc_under_noise_stays_close_to_the_full_solve_mpc():
    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, noise=0.01)
    J_full = -rollout(env, BODDPPolicy(env, mode="mpc"), seed=0).episode_return
    J_rti = -rollout(env, BODDPPolicy(env, mode="mpc", real_time=True), seed=0).episode_return
    J_fb = -rollout(env, BODDPPolicy(env, mode="feedback"), seed=0).episode_return
    assert abs(J_rti / J_full - 1) < 0.05 and J_rti < J_fb  # closer to the MPC than to feedback alone


def test_real_time_must_be_a_bool():
    env = gym.make("BODDP-Car-v0")
    with pytest.raises(TypeError, match="real_time must be True or False"):
        BODDPPolicy(env, mode="mpc", real_time="yes")


def test_the_policy_passes_what_is_left_of_its_deadline_to_the_iterations(monkeypatch):
    import planners.policy as policy_module

    env = gym.make("BODDP-Car-v0", w_t_over_w_e=1.0, noise=0.01)
    budgets = []

    def recording(*args, time_budget_s=None, **kwargs):
        budgets.append(time_budget_s)
        return real_time_iteration(*args, **kwargs)

    monkeypatch.setattr(policy_module, "real_time_iteration", recording)
    rollout(env, BODDPPolicy(env, mode="mpc", real_time=True, mpc_max_iter=3, mpc_time_budget_ms=5.0), seed=0)
    assert len(budgets) == 99 and all(0 < b < 5e-3 for b in budgets)  # the task's construction is counted
    budgets.clear()
    rollout(env, BODDPPolicy(env, mode="mpc", real_time=True, mpc_max_iter=3), seed=0)
    assert budgets == [None] * 99
    with pytest.raises(ValueError, match="mpc_time_budget_ms needs real_time=True"):
        BODDPPolicy(env, mode="mpc", mpc_time_budget_ms=1.0)
    for bad in (0.0, -2, math.inf, True):
        with pytest.raises(ValueError, match="mpc_time_budget_ms must be a finite number > 0"):
            BODDPPolicy(env, mode="mpc", real_time=True, mpc_time_budget_ms=bad)


def test_benchmark_contender_names_parse_to_policies():
    from benchmarks.mpc import make_policy

    env = gym.make("BODDP-Car-v0")
    settings = {c: (p.real_time, p.mpc_max_iter, p.mpc_time_budget_ms)
                for c in ("full", "rti-1", "rti-20@0.8ms", "rti-20@0.8x", "full+check")
                for p in [make_policy(env, c)]}
    assert settings == {"full": (False, 20, None), "rti-1": (True, 1, None), "rti-20@0.8ms": (True, 20, 0.8),
                        "rti-20@0.8x": (True, 20, 0.8), "full+check": (False, 20, None)}  # 0.8 × the car's 1 ms
    assert make_policy(env, "full").mpc_check is None and make_policy(env, "full+check").mpc_check is not None
    quad = make_policy(gym.make("BODDP-Quadcopter-v0"), "rti-20@0.8x")
    assert quad.mpc_time_budget_ms == pytest.approx(4.0)
    with pytest.raises(ValueError, match="contender must be"):
        make_policy(env, "rti-2@fast")


def test_the_mpc_benchmark_writes_times_gaps_and_a_profile(tmp_path):
    from benchmarks import mpc

    result = mpc.main(["--quick", "--seeds", "2", "--contenders", "full", "rti-1", "full+check", "--out",
                       str(tmp_path)])
    saved = json.loads((tmp_path / "mpc.json").read_text())
    assert [(c["ratio"], c["noise"], c["episodes"]) for c in saved["cases"]] == [(1.0, 0.0, 1), (1.0, 0.01, 2)]
    noisy = saved["cases"][1]["contenders"]
    assert len(noisy["rti-1"]["J"]) == 2 and noisy["rti-1"]["replan_ms"]["count"] == 2 * 99
    gap = np.mean(noisy["rti-1"]["J"]) / np.mean(noisy["full"]["J"]) - 1
    assert noisy["rti-1"]["gap"] == pytest.approx(gap, rel=1e-12) and noisy["full"]["gap"] == 0.0
    parts = saved["profile"][0]["parts"]
    assert set(parts) == {"derivatives", "backward", "forward", "cost", "rest"}
    assert parts["derivatives"]["calls_per_replan"] >= 1 and sum(p["share"] for p in parts.values()) == pytest.approx(1)
    table = (tmp_path / "mpc.md").read_text()
    assert "| car 1 | 0.01 |" in table and "Where an rti-1 re-plan's time goes" in table
    assert "Cases at both targets: rti-1 " in table and "full+check 0" not in table   # targets: rti only
    guarded = noisy["full+check"]
    assert "checked" not in noisy["full"] and 0 <= guarded["replaced"] <= guarded["checked"] <= 2 * 99
    assert f"| car 1 | 0.01 | {guarded['checked']} of 198 | {guarded['replaced']} of 198 |" in table
    row = next(line for line in table.splitlines() if line.startswith("| car 1 | 0.01 | 7."))
    assert row.count("✓") + row.count("✗") == 1   # the targets mark rti-1 only, not full+check
    assert result["cases"][0]["contenders"]["rti-1"]["J_mean"] == pytest.approx(7.335, rel=1e-3)


def test_the_mpc_benchmark_runs_a_chosen_case_at_chosen_noises_without_the_profile(tmp_path):
    from benchmarks import mpc

    mpc.main(["--cases", "car-inf", "--noises", "0", "--no-profile", "--contenders", "full", "rti-1",
              "--out", str(tmp_path)])
    saved = json.loads((tmp_path / "mpc.json").read_text())
    assert [(c["ratio"], c["noise"]) for c in saved["cases"]] == [(math.inf, 0.0)] and saved["profile"] == []
    assert "Where an rti-1" not in (tmp_path / "mpc.md").read_text()
    with pytest.raises(SystemExit):
        mpc.main(["--cases", "car-1", "--noises", "-0.1", "--out", str(tmp_path)])


def test_the_paired_gap_interval_brackets_the_gap():
    from benchmarks.mpc import paired_gap

    rng = np.random.default_rng(1)
    ref = rng.uniform(1, 2, 30)
    gap, lo, hi = paired_gap(ref * 1.05, ref)
    assert gap == pytest.approx(0.05) and lo == pytest.approx(0.05) and hi == pytest.approx(0.05)  # paired: no spread
    gap, lo, hi = paired_gap(ref + rng.normal(0, 0.1, 30), ref)
    assert lo < gap < hi


def test_task_remaining_equals_replace_and_checks_what_it_changes():
    from bo_ddp_gym.tasks import quadcopter_task

    task = quadcopter_task(199.0)
    x = task.x_start + 0.1
    fast, slow = task.remaining(40, x), task.replace(horizon=40, x_start=x)
    for field in dataclasses.fields(task):
        a, b = getattr(fast, field.name), getattr(slow, field.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, field.name
    assert task.horizon == 100 and np.array_equal(task.x_start, quadcopter_task(199.0).x_start)  # a copy
    with pytest.raises(ValueError, match="x_start must be finite"):
        task.remaining(40, np.full(task.n, np.nan))
    with pytest.raises(ValueError, match="horizon must be an integer >= 1, got 0"):
        task.remaining(0, x)
    with pytest.raises(ValueError, match=r"x_target must have shape \(12,\)"):
        task.remaining(40, x, np.zeros(3))


def test_the_compiled_cost_and_the_bound_forward_pass_match_their_references(car_plan):
    from planners.forward import forward_pass
    from planners.kernels import cost_nb

    problem, plan = car_plan
    task, flow = problem.task, problem.flow
    rng = np.random.default_rng(0)
    X, U, T = plan.X + rng.normal(0, 0.1, plan.X.shape), plan.U * 0.9, plan.T * 1.1
    J = cost_nb(X, U, T, task.u_ref, task.x_target, task.w_e, task.w_t, task.w_f)
    assert J == pytest.approx(task.total_cost(X, U, T), rel=1e-13)
    k, K = rng.normal(0, 0.01, plan.k.shape), plan.K
    tau_lo, tau_hi = np.maximum(plan.T - task.tau_trust, 0), np.minimum(plan.T + task.tau_trust, task.tau_max)
    run = flow.bound_forward_pass(task.x_start, plan.X, plan.U, plan.T, k, K, task.u_lower, task.u_upper, tau_lo, tau_hi,
                                  task.tau_min)
    for alpha in (1.0, 0.1, 0.0):
        got = [a.copy() for a in run(alpha)]
        want = forward_pass(flow, task.x_start, plan.X, plan.U, plan.T, k, K, alpha, task.u_lower, task.u_upper,
                            tau_lo, tau_hi, task.tau_min)
        for g, w in zip(got, want):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-13)
