"""The solver's defaults on systems it was not tuned on (issue 19): benchmarks/systems models from the
solver's defaults against independent answers (Pontryagin's bang-bang time, IPOPT), the cold-start
multi-start and the saddle break."""
from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.systems.double_integrator import DoubleIntegrator
from benchmarks.systems.pendulum import Pendulum
from benchmarks.systems.unicycle import Unicycle
from bo_ddp_gym import TaylorFlow, make_task
from planners import Problem, SolverOptions, solve
from planners.problem import car_problem


@pytest.fixture(scope="module")
def flows():
    return {cls.name: TaylorFlow(cls(), order=4) for cls in (DoubleIntegrator, Pendulum, Unicycle)}


@pytest.mark.parametrize("start", [[1.0, 0.0], [2.0, 1.0], [-1.5, 0.5]])
def test_minimum_time_double_integrator_matches_pontryagins_bang_bang_time(flows, start):
    """At w_t/w_e = ∞ the optimum of ẍ = u, |u| ≤ 1 is bang-bang with one switch; its time is known in closed
    form. The plan's time may undercut it only by what the terminal penalty w_f·‖e‖² buys (≪ 1e-3 s)."""
    model = DoubleIntegrator()
    task = make_task(model, w_t_over_w_e=math.inf, x_start=start)
    plan = solve(Problem(task, flows[model.name]))
    t_star = model.minimum_time(np.asarray(start))
    assert plan.converged, plan.reason
    assert plan.time == pytest.approx(t_star, abs=1e-3)
    saturated = np.abs(plan.U[:, 0]) > 0.99
    assert plan.T[saturated].sum() > 0.98 * plan.time       # bang-bang for 98 % of the time (the rest: ~1 ms steps)
    long = plan.T > 0.01
    assert np.sum(np.diff(np.sign(plan.U[long, 0])) != 0) == 1   # one switch


def test_minimum_time_formula_is_pontryagins():
    """The reference itself: t* = v + 2·sqrt(p + v²/2) above the switching curve (1 → 2 s, (2, 1) → 1 + 2·sqrt 2.5)."""
    m = DoubleIntegrator()
    assert m.minimum_time([1.0, 0.0]) == pytest.approx(2.0)
    assert m.minimum_time([2.0, 1.0]) == pytest.approx(1 + 2 * math.sqrt(2.5))
    assert m.minimum_time([-1.0, 0.0]) == pytest.approx(2.0)
    assert DoubleIntegrator(max_accel=4.0).minimum_time([4.0, 0.0]) == pytest.approx(2.0)


def test_a_symmetric_default_guess_is_moved_off_its_saddle(flows):
    """A unicycle at rest with its target 1 m to its side: at U = 0, ∂J/∂u = 0 exactly (driving or turning alone
    does not move it sideways), so the iterations never leave it. The default guess is moved off it first."""
    task = make_task(Unicycle(), w_t_over_w_e=1.0)
    problem = Problem(task, flows["unicycle"])
    plan = solve(problem)
    assert "saddle" in plan.reason and plan.converged
    assert plan.terminal_error < 0.01
    stuck = solve(problem, saddle_offset=0.0, tau_starts=())
    assert stuck.terminal_error > 0.9        # the old behaviour: it never leaves the start
    given = solve(problem, U0=np.zeros((task.horizon, task.m)))
    assert "saddle" not in given.reason      # a guess the user gives is used as given


def test_a_default_guess_with_a_gradient_is_not_moved(flows):
    task = make_task(Unicycle(), w_t_over_w_e=1.0, x_target=[2.0, 1.0, math.pi / 2])
    assert "saddle" not in solve(Problem(task, flows["unicycle"]), tau_starts=()).reason


def test_cold_solves_keep_the_best_of_the_tau_starts(flows):
    """The pendulum swing-up has one local minimum per pump count; which one a solve ends in depends on the
    initial total time. The default solve runs one start per τ₀, keeps the best converged one and counts all
    their iterations."""
    task = make_task(Pendulum(), w_t_over_w_e=1.0)
    problem = Problem(task, flows["pendulum"])
    plan = solve(problem)
    fractions = [0.5, *SolverOptions().tau_starts]
    assert [s["tau0"] for s in plan.starts] == pytest.approx([f * task.tau_max for f in fractions])
    assert plan.cost == pytest.approx(min(s["J"] for s in plan.starts if s["converged"]), rel=1e-12)
    assert plan.iterations == sum(s["iterations"] for s in plan.starts)
    Js = [s["J"] for s in plan.starts]
    assert max(Js) > 1.02 * min(Js)                      # the starts really end in different minima here
    singles = [solve(problem, T0=np.full(task.horizon, f * task.tau_max)) for f in fractions]
    assert all(s.starts == [] for s in singles)          # a given T0 is one start
    assert plan.cost <= min(s.cost for s in singles) * (1 + 1e-5)   # no worse than the single starts run longer
    one = solve(problem, tau_starts=())
    assert one.cost == pytest.approx(singles[0].cost, rel=1e-12) and one.starts == []


def test_the_short_start_finds_the_two_link_arms_minimum_time_plan():
    """The two-link arm of benchmarks/zoo.py at w_t/w_e = ∞: from τ₀ = 0.3, 0.5 or 0.8·τ_max (3-8 s of its 10 s
    budget) every start crawls at μ ~ 1e4-1e6 and ends 60 % above IPOPT's optimum; from 0.1·τ_max (1 s) it
    converges to that optimum. Checked against IPOPT on the same discretized problem."""
    pytest.importorskip("casadi", reason="the `nlp` extra is not installed")
    from benchmarks.zoo import _guess, make_case
    from planners.nlp import solve_nlp

    task = make_case("two_link_arm", math.inf, "A")
    problem = Problem.from_task(task)
    ipopt = solve_nlp(task, U0=_guess(task, "offset", None)[0])   # the zoo's best guess here
    plan = solve(problem)
    assert plan.converged, plan.reason
    assert plan.cost <= ipopt.cost * 1.005
    assert min(s["J"] for s in plan.starts if s["tau0"] > 0.2 * task.tau_max) > 1.3 * ipopt.cost


def test_multistart_starts_stop_at_a_stall_instead_of_running_to_max_iter(flows):
    """The double integrator at w_t/w_e = 0.33: from τ₀ = 0.3·τ_max the box-QP iterations have J to 7 digits
    after ~45 iterations, then alternate accepted and rejected steps with μ ~ 30-100 (above mu_converge_max)
    until max_iter. The starts of a cold solve stop on the stall-and-probe test there: the same optimum
    (IPOPT's) in a fraction of the iterations. tol_stall_start = 0 turns the test off (the old behaviour)."""
    task = make_task(DoubleIntegrator(), w_t_over_w_e=0.33)
    problem = Problem(task, flows["double_integrator"])
    plan, slow = solve(problem), solve(problem, tol_stall_start=0.0)
    assert plan.converged and slow.converged
    assert any(s["iterations"] >= 1000 for s in slow.starts)          # a start ran to max_iter (and the fallback)
    assert plan.iterations < 0.5 * slow.iterations
    assert plan.cost <= slow.cost * (1 + 1e-7)
    pytest.importorskip("casadi")
    from planners.nlp import solve_nlp

    nlp = solve_nlp(task, U0=plan.U, T0=plan.T)
    assert plan.cost <= nlp.cost * (1 + 1e-6)


def test_the_starts_stall_test_is_looser_than_the_polish_and_keeps_the_optimum():
    """The zoo's cart-pole at w_t/w_e = 1, case B: with the polish's tolerance (tol_stall = 2e-6) the starts
    crawl on for hundreds of iterations at ~1e-6 per iteration; tol_stall_start (1e-4) stops them about half
    as soon at the same optimum. The polish after the interior-point stages keeps tol_stall: the paper car's
    single-start solve at w_t/w_e = ∞ (stages, then the polish) does not depend on tol_stall_start."""
    from benchmarks.zoo import make_case

    task = make_case("cartpole", 1.0, "B")
    problem = Problem(task, TaylorFlow(task.model, order=4))
    plan, tight = solve(problem), solve(problem, tol_stall_start=2e-6)
    assert plan.converged and tight.converged
    assert plan.iterations < 0.7 * tight.iterations, (plan.starts, tight.starts)
    assert plan.cost <= tight.cost * (1 + 1e-6)
    # the best start, finished, ends where μ reached mu_max on the probe's word alone: that too is handed on to
    # the interior-point stages, which find the better minimum (without them: 0.67 % higher)
    box_qp = solve(problem, barrier="off")
    assert "no acceptable step at a first-order minimum" in box_qp.reason
    assert plan.cost < box_qp.cost * (1 - 1e-3)
    car = car_problem(math.inf)
    T0 = np.full(car.task.horizon, car.task.tau_init)
    a, b = solve(car, T0=T0), solve(car, T0=T0, tol_stall_start=0.0)
    assert a.stages and a.iterations == b.iterations and a.cost == b.cost


def test_finishing_a_stalled_start_keeps_it_when_the_continuation_does_not_converge():
    """solve()'s _finish: a start stopped on the loose stall test is continued with the tight one; the
    continuation replaces it only when it converged (else the stalled start stays, for the interior-point
    stages), and the iterations count both parts."""
    from planners.solver import _finish, _solve_from

    task = make_task(Pendulum(), w_t_over_w_e=3.0)
    problem = Problem(task, TaylorFlow(task.model, order=4))
    T0 = np.full(task.horizon, task.tau_init)
    start = _solve_from(problem, np.zeros((task.horizon, task.m)), T0, SolverOptions(), stall=True)
    assert start.stalled and "< 0.0001" in start.reason
    J, its = start.cost, start.iterations
    kept = _finish(problem, start, SolverOptions(max_iter=2))
    assert kept is start and kept.cost == J and kept.stalled and kept.iterations == its + 2
    start = _solve_from(problem, np.zeros((task.horizon, task.m)), T0, SolverOptions(), stall=True)
    done = _finish(problem, start, SolverOptions())
    assert done.converged and done.cost <= J and done.iterations > its and "< 0.0001" not in done.reason


def test_the_polish_after_the_stages_gets_what_they_left_of_max_iter():
    """barrier_polish_iter's default lets the polish use the rest of max_iter (the cap was 200: the quadcopter
    at ∞ with N ≥ 800 ended unconverged there). The zoo's two-link arm at ∞ (case A, one start) still runs
    out, but after all 500 iterations the stages left it, and lower."""
    from benchmarks.zoo import make_case

    task = make_case("two_link_arm", math.inf, "A")
    problem = Problem(task, TaylorFlow(task.model, order=4))
    plan, capped = solve(problem, tau_starts=()), solve(problem, tau_starts=(), barrier_polish_iter=200)
    stages = sum(st["iterations"] for st in plan.stages)
    assert plan.iterations - stages == SolverOptions().max_iter - stages > 200
    assert f"polish iteration limit ({SolverOptions().max_iter - stages})" in plan.reason
    assert capped.iterations - stages == 200 and plan.cost < capped.cost


def test_a_stalled_best_start_also_runs_the_interior_point_stages():
    """A stall can be a poorer local minimum: the zoo's cart-pole at w_t/w_e = 3 (benchmarks/zoo.py case A)
    stalls at J 35.247 from τ₀ = τ_max/2, its best start; the interior-point stages from that start reach
    35.201, within 1e-4 of IPOPT started from the plan (without them the cold solve ends 0.13 % higher)."""
    from bo_ddp_gym.models import make_model

    task = make_task(make_model("cartpole"), w_t_over_w_e=3.0)
    problem = Problem(task, TaylorFlow(task.model, order=4))
    plan, box_qp = solve(problem), solve(problem, barrier="off")
    assert plan.converged and "interior-point fallback kept" in plan.reason, plan.reason
    assert box_qp.stalled and plan.cost < box_qp.cost * (1 - 1e-3)
    assert plan.iterations == sum(s["iterations"] for s in plan.starts)
    pytest.importorskip("casadi")
    from planners.nlp import solve_nlp

    nlp = solve_nlp(task, U0=plan.U, T0=plan.T)
    assert plan.cost <= nlp.cost * (1 + 1e-4)


@pytest.mark.parametrize("bad", [{"tau_starts": (0.0,)}, {"tau_starts": (1.5,)}, {"tau_starts": (math.nan,)},
                                 {"saddle_offset": 1.0}, {"saddle_offset": -0.1}, {"saddle_tol": -1.0}])
def test_bad_multistart_options_name_the_value(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        SolverOptions(**bad)


def test_unicycle_parallel_park_reaches_the_nlp_optimum(flows):
    """The case the saddle break is for, against IPOPT from the off-centre guess that leaves the saddle."""
    pytest.importorskip("casadi")
    from planners.nlp import solve_nlp

    task = make_task(Unicycle(), w_t_over_w_e=1.0)
    plan = solve(Problem(task, flows["unicycle"]))
    half = 0.5 * (task.u_upper - task.u_lower)
    nlp = solve_nlp(task, U0=np.tile(0.1 * half, (task.horizon, 1)))
    assert nlp.terminal_error < 0.01
    assert plan.cost <= nlp.cost * (1 + 1e-3)


def test_integration_error_flags_a_plan_that_exploits_the_taylor_step():
    """The planar quadrotor's minimum-time plan at τ_max = 0.1 s puts its time into a few long steps where the
    order-4 Taylor step is far from the flow; at τ_max = 0.02 s (N = 500, the same 10 s budget) it is not."""
    from benchmarks.systems.planar_quadrotor import PlanarQuadrotor
    from planners.optimality import integration_error

    model = PlanarQuadrotor()
    flow = TaylorFlow(model, order=4)
    target = [-1.0, 2.0, 0.0, 0.0, 0.0, 0.0]
    coarse = solve(Problem(make_task(model, w_t_over_w_e=math.inf, x_target=target), flow), tau_starts=())
    assert coarse.integration_error > 10 * coarse.terminal_error and coarse.integration_error > 1e-3
    assert "WARNING: the Taylor steps are inaccurate" in coarse.summary()
    # the check itself: a sub-stepped rollout of an accurate plan agrees with the plan
    fine_task = make_task(model, w_t_over_w_e=1.0, horizon=200, tau_max=0.02, x_target=target)
    fine = solve(Problem(fine_task, flow), tau_starts=())
    assert fine.integration_error < 1e-3 and "WARNING" not in fine.summary()
    assert integration_error(fine.problem, fine.U, fine.T, substeps=1) == 0.0


def test_bo_ddp_plan_warns_about_inaccurate_taylor_steps_and_tau_max_fixes_it(capsys):
    """The cart-pole swing-up at τ_max = 0.1 s ends ~1.8 from where the flow takes its controls; the CLI
    says so on stderr (exit 0: the plan itself converged), and --tau-max with --horizon gives a plan
    without the warning."""
    from planners.cli import main as cli

    assert cli(["plan", "cartpole", "--wt-we", "3"]) == 0
    captured = capsys.readouterr()
    assert "warning: the Taylor steps are inaccurate" in captured.err and "integration" in captured.out
    assert cli(["plan", "cartpole", "--wt-we", "3", "--horizon", "400", "--tau-max", "0.025"]) == 0
    assert "Taylor steps are inaccurate" not in capsys.readouterr().err


def test_the_fallback_does_not_replace_a_converged_plan_by_a_lower_unconverged_one(flows):
    """_better_of applies the multi-start's rule: the lowest J among converged plans, else the lowest J (the
    zoo's planar quadrotor at w_t/w_e = 1 ended on an interior-point polish at its iteration cap, 1e-5 lower
    than the converged box-QP plan, and was reported unconverged)."""
    import dataclasses

    from planners.solver import _better_of

    task = make_task(DoubleIntegrator(), w_t_over_w_e=1.0)
    base = solve(Problem(task, flows["double_integrator"]), tau_starts=())

    def plan(J, ok):
        return dataclasses.replace(base, cost=J, converged=ok, reason="", iterations=10)

    assert _better_of(plan(2.0, True), plan(1.9, False)).cost == 2.0        # converged kept over lower unconverged
    assert _better_of(plan(2.0, True), plan(1.9, True)).cost == 1.9
    assert _better_of(plan(2.0, False), plan(1.9, False)).cost == 1.9
    assert _better_of(plan(2.0, False), plan(2.1, True)).cost == 2.0        # lower J when the box-QP one is not converged
    assert _better_of(plan(2.0, True), plan(1.9, False)).iterations == 20   # both attempts counted
