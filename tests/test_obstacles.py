"""Obstacles (issue 15): the task's balls, the augmented-Lagrangian terms and their derivatives, BO-DDP around
them against IPOPT under the same constraints, and the errors a user gets."""
from __future__ import annotations

import numpy as np
import pytest

from bo_ddp_gym.tasks import Obstacle, car_task, quadcopter_task
from planners.constrained import solve_constrained
from planners.problem import car_problem
from planners.solver import solve

ON_PATH = (0.55, 2.28, 0.3)   # a circle on the car's unconstrained w_t/w_e = 1 path (its state at step 50)


def test_obstacle_specs_are_read_by_state_name_and_checked():
    car = car_task(1.0, obstacles=[ON_PATH])
    assert car.obstacles == (Obstacle((0.55, 2.28), 0.3, (0, 1)),)
    quad = quadcopter_task(199.0, obstacles=[(1.0, 2.0, 3.0, 0.5)])
    assert quad.obstacles[0].indices == (0, 1, 2)
    np.testing.assert_allclose(car.clearances(np.array([[0.55, 2.28, 0, 0], [0.55, 2.58, 0, 0]])), [[-0.09], [0.0]],
                               atol=1e-12)
    with pytest.raises(ValueError, match="states named"):
        car_task(1.0, obstacles=[(1.0, 1.0, 1.0, 0.5)])   # the car has no z
    with pytest.raises(ValueError, match="radius must be finite and > 0"):
        car_task(1.0, obstacles=[(1.0, 1.0, 0.0)])
    assert car.remaining(10, car.x_start).obstacles == car.obstacles


def test_the_augmented_lagrangian_derivatives_match_finite_differences():
    problem = car_problem(1.0, obstacles=[ON_PATH, (1.2, 2.8, 0.2)])
    plan = solve(car_problem(1.0), tau_starts=())
    rng = np.random.default_rng(0)
    lam = rng.uniform(0, 2, (problem.task.horizon, 2))
    p = problem.with_multipliers(lam, 50.0)
    X = plan.X + rng.normal(0, 0.05, plan.X.shape)
    c = p.constraint_values(X)
    active = lam + 50.0 * c > 0
    assert active.any() and not active.all()   # both branches of max(0, λ + ρc) are exercised
    lz, _ = p.stage_derivatives(plan.U, plan.T, X)
    Vx, _ = p.terminal_derivatives(X[-1])
    h = 1e-6
    for k, i in [(50, 0), (50, 1), (49, 1), (99, 0)]:
        e = np.zeros_like(X)
        e[k, i] = h
        fd = (p.constraint_cost(X + e) - p.constraint_cost(X - e)) / (2 * h)
        assert lz[k, i] == pytest.approx(fd, rel=1e-5, abs=1e-7), (k, i)
    e = np.zeros_like(X)
    e[-1, 0] = h
    fd = (p.constraint_cost(X + e) - p.constraint_cost(X - e)) / (2 * h)
    assert Vx[0] - 2 * p.task.w_f * (X[-1, 0] - p.task.x_target[0]) == pytest.approx(fd, rel=1e-5, abs=1e-7)


def test_a_binding_obstacle_is_avoided_at_every_step_state_and_costs_something():
    free = solve(car_problem(1.0), tau_starts=())
    problem = car_problem(1.0, obstacles=[ON_PATH])
    assert problem.task.clearances(free.X[1:]).min() < -0.05   # the unconstrained plan goes through it
    r = solve_constrained(problem, tau_starts=())
    assert r.converged and r.violation <= 1e-6 and len(r.outer) > 1
    assert problem.task.clearances(r.X[1:]).min() >= -1e-6
    assert r.cost > free.cost * 1.01
    assert r.cost == pytest.approx(problem.task.total_cost(r.X, r.U, r.T), rel=1e-12)   # eq. (9), not the AL


def test_an_obstacle_off_the_path_changes_nothing():
    free = solve(car_problem(1.0), tau_starts=())
    r = solve_constrained(car_problem(1.0, obstacles=[(-3.0, -3.0, 0.5)]), tau_starts=())
    assert r.converged and r.violation < -1 and len(r.outer) == 2   # a loose inner solve, then a tight one
    assert r.outer[0]["penalty"] == r.outer[1]["penalty"] / 10 and not r.outer[0]["final_tolerances"]
    assert r.cost == pytest.approx(free.cost, rel=1e-10)


def test_a_start_inside_an_obstacle_is_a_clear_error():
    with pytest.raises(ValueError, match=r"x_start is inside obstacle 0 \(center \(0.0, 0.0\), radius 0.5\): r² − ‖p − center‖² = 0.25"):
        solve_constrained(car_problem(1.0, obstacles=[(0.0, 0.0, 0.5)]))


def test_bo_ddp_around_an_obstacle_matches_ipopt_under_the_same_constraint():
    pytest.importorskip("casadi", reason="the NLP reference needs the nlp extra")
    from planners.nlp import solve_nlp

    problem = car_problem(1.0, obstacles=[ON_PATH])
    r = solve_constrained(problem)
    nlp = [solve_nlp(problem.task), solve_nlp(problem.task, U0=r.U, T0=r.T)]
    best = min((n for n in nlp if n.success), key=lambda n: n.cost)
    assert problem.task.clearances(best.X[1:]).min() >= -1e-6   # IPOPT's optimum respects it too
    assert r.cost <= best.cost * (1 + 5e-3)
    assert r.cost >= best.cost * (1 - 1e-4)   # below IPOPT only by the 1e-6 tolerance, not by cutting through


def test_a_collision_ends_the_episode_with_the_documented_penalty():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from bo_ddp_gym.envs.batch import COLLISION_PENALTY
    from planners.policy import BODDPPolicy

    env = gym.make("BODDP-Car-v0", obstacles=[ON_PATH])
    free = BODDPPolicy(gym.make("BODDP-Car-v0"), mode="open_loop")   # the unconstrained plan: straight through
    obs, info = env.reset(seed=0)
    rewards, k, done = [], 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(free.action(info["state"], k))
        rewards.append(reward)
        done, k = terminated or truncated, k + 1
        if not done:
            assert info["collision"] is False
    assert terminated and info["collision"] and k < 100
    task = env.unwrapped.task
    assert task.clearances(info["state"][None]).min() < -1e-6
    stage = free.plan.T[k - 1] * (task.w_e * np.sum((free.plan.U[k - 1] - task.u_ref) ** 2) + task.w_t)
    d = info["state"] - task.x_target
    assert rewards[-1] == pytest.approx(-(stage + task.w_f * d @ d + COLLISION_PENALTY), rel=1e-9)


def test_the_vector_env_reports_collisions_per_env():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    venv = gym.make_vec("BODDP-Car-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        obstacles=[(0.05, 0.0, 0.2)])
    venv.reset(seed=0, options={"state": np.array([0.05, -0.3, 0.0, 3.0])})   # heading +y: 0.3 m in 0.1 s, inside
    _, reward, terminated, _, info = venv.step(np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(info["collision"], [True, False])
    np.testing.assert_array_equal(terminated, [True, False])
    assert reward[0] < -1e4 < reward[1]


def test_the_planner_policy_plans_around_the_envs_obstacles():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    env = gym.make("BODDP-Car-v0", obstacles=[ON_PATH])
    plan = solve_constrained(car_problem(1.0, obstacles=[ON_PATH]))
    for kwargs in ({"mode": "open_loop"}, {"mode": "feedback"}, {"mode": "mpc"}, {"mode": "mpc", "real_time": True}):
        traj = rollout(env, BODDPPolicy(env, **kwargs), seed=0)
        assert traj.length == 100 and not any(i["collision"] for i in traj.infos), kwargs
        assert -traj.episode_return == pytest.approx(plan.cost, rel=1e-6), kwargs


def test_the_cli_plans_around_obstacles_and_rejects_bad_ones(tmp_path, capsys):
    import json

    from planners.cli import main

    path = tmp_path / "plan.json"
    assert main(["plan", "car", "--obstacles", "0.55,2.28,0.3", "--json", str(path)]) == 0
    out = json.loads(path.read_text())
    assert out["violation"] <= 1e-6 and out["obstacles"] == [{"center": [0.55, 2.28], "radius": 0.3, "indices": [0, 1]}]
    assert "augmented-Lagrangian rounds" in capsys.readouterr().out
    assert main(["plan", "car", "--obstacles", "0,0,0.5"]) == 2           # the start is inside
    assert "x_start is inside obstacle 0" in capsys.readouterr().err
    assert main(["plan", "car", "--obstacles", "1,1,1,0.5"]) == 2         # a sphere for the planar car
    with pytest.raises(SystemExit):
        main(["plan", "car", "--obstacles", "a,b"])


@pytest.mark.parametrize("env_id,free_id", [("BODDP-CarObstacles-v0", "BODDP-Car-v0"),
                                            ("BODDP-QuadcopterObstacles-v0", "BODDP-Quadcopter-v0")])
def test_the_obstacle_envs_block_the_unconstrained_optimum_and_the_planner_goes_around(env_id, free_id):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import bo_ddp_gym  # noqa: F401
    from planners.policy import BODDPPolicy
    from planners.rollouts import rollout

    env = gym.make(env_id)
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    free = BODDPPolicy(gym.make(free_id), mode="open_loop")
    blocked = rollout(env, free, seed=0)                     # the unconstrained plan, replayed here, collides
    assert blocked.infos[-1]["collision"] and blocked.length < env.unwrapped.task.horizon
    around = rollout(env, BODDPPolicy(env, mode="feedback"), seed=0)
    assert around.length == env.unwrapped.task.horizon and not any(i["collision"] for i in around.infos)
    vec = gym.make_vec(env_id, num_envs=2)
    assert vec.task.obstacles == env.unwrapped.task.obstacles


def test_the_obstacle_benchmark_writes_its_table_and_figures(tmp_path):
    from benchmarks import obstacles

    result = obstacles.main(["--quick", "--reps", "1", "--out", str(tmp_path)])
    row = result["cases"][0]
    assert (row["system"], row["ratio"]) == ("car", 1.0)
    assert row["free"]["min_clearance"] < 0 <= row["bo_ddp"]["violation"] + 1e-6   # it blocks the free plan
    assert row["bo_ddp"]["violation"] <= 1e-6 and row["bo_ddp"]["converged"]
    table = (tmp_path / "obstacles.md").read_text()
    assert "| car 1 |" in table and (tmp_path / "obstacles.png").exists()
    assert row["barrier"]["violation"] < 0 and row["barrier"]["sides"] == [1, 1]   # the other class: both on the left
    assert row["bo_ddp"]["sides"] == [-1, -1] and "barrier plan" in table
    if "nlp" in row:   # IPOPT's best is the barrier's class; BO-DDP is at IPOPT's optimum of its own class
        assert row["nlp"]["guess"] == "from the barrier plan" and not row["bo_ddp"]["same_class_as_best"]
        assert abs(row["bo_ddp"]["class_gap"]) < 5e-3 and obstacles.meets(row) == (row["bo_ddp"]["time_s"] <= 0.5)


def test_dagger_labels_respect_the_envs_obstacles():
    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401
    from planners.rl.dagger import expert_label

    env = gym.make("BODDP-CarObstacles-v0").unwrapped
    env.reset(seed=0)
    label, plan = expert_label(env, env.state, 0, env.x_target)
    assert plan.violation <= 1e-6 and plan.outer   # the label's plan goes around the circles
    env.step(label.action)
    label2, plan2 = expert_label(env, env.state, 1, env.x_target, previous=plan)
    task = env.task
    first = plan.T[0] * (task.w_e * np.sum((plan.U[0] - task.u_ref) ** 2) + task.w_t)
    assert plan2.violation <= 1e-6   # principle of optimality: the tail of the plan is the next label's plan
    assert plan2.cost == pytest.approx(plan.cost - first, rel=1e-4)


def test_the_interior_point_stages_run_in_the_first_round_only_and_the_quadcopter_at_inf_reaches_ipopt(monkeypatch):
    """Later rounds continue from the last plan with box-QP iterations only: with the stages re-run the
    quadcopter at ∞ ended 2.2 % above IPOPT's 2.9317 (benchmarks/obstacles.py)."""
    import math

    import planners.constrained as module
    from benchmarks.obstacles import problem

    asked = []
    original = module.solve

    def recording(p, **kwargs):
        asked.append(kwargs.get("barrier", "auto"))
        return original(p, **kwargs)

    monkeypatch.setattr(module, "solve", recording)
    r = solve_constrained(problem("quadcopter", math.inf))
    assert asked[0] == "auto" and set(asked[1:]) == {"off"} and len(asked) > 2
    assert r.violation <= 1e-6 and r.cost <= 2.9317 * 1.01


def test_the_eq10_warm_start_runs_in_the_first_round_only(monkeypatch):
    import planners.constrained as module
    from bo_ddp_gym.tasks import QUADCOPTER_OBSTACLES
    from planners.problem import quadcopter_problem

    asked = []
    original = module.solve

    def recording(problem, **kwargs):
        asked.append(kwargs.get("warm_start"))
        return original(problem, **kwargs)

    monkeypatch.setattr(module, "solve", recording)
    r = solve_constrained(quadcopter_problem(199.0, obstacles=QUADCOPTER_OBSTACLES), warm_start=True, tau_starts=())
    assert r.violation <= 1e-6 and len(asked) == len(r.outer) > 1
    assert asked[0] is True and not any(asked[1:])


def test_rounds_that_no_longer_lower_j_end_the_outer_loop_as_converged():
    """The car at ∞ (w_e = 0): its inner solves end at their iteration limit; two feasible rounds without
    lowering J by 1e-8 end the loop (it used to run all 12 rounds, 11,226 iterations, at the same J)."""
    import math

    from benchmarks.obstacles import problem

    r = solve_constrained(problem("car", math.inf))
    assert r.converged and r.violation <= 1e-6 and "J unchanged to 1e-08" in r.reason
    assert len(r.outer) <= 6 and r.cost <= 2.73906 * 1.005   # IPOPT's optimum (results/obstacles)
    J = [o["J"] for o in r.outer if o["final_tolerances"] and o["violation"] <= 1e-6]
    assert len(J) >= 3 and all(abs(b - J[0]) <= 1e-8 * J[0] * 3 for b in J[1:])


def test_the_log_barrier_alternative_keeps_every_plan_feasible_and_finds_the_other_class():
    """solve_state_barrier starts from the plan that does not move and never leaves the feasible set; on the car
    with its two default circles it passes both on the left, a class 1.3 % cheaper than the one the augmented
    Lagrangian's default start leads to; both are constrained optima (each method started at the other's
    plan with its multipliers stays there), and IPOPT warm from the barrier's plan agrees."""
    from bo_ddp_gym.tasks import CAR_OBSTACLES
    from planners.constrained import solve_state_barrier

    problem = car_problem(1.0, obstacles=CAR_OBSTACLES)
    b = solve_state_barrier(problem)
    a = solve_constrained(problem)
    assert b.converged and b.violation < 0 and all(o["violation"] < 0 for o in b.outer)   # inside at every stage
    assert [o["weight"] for o in b.outer] == pytest.approx([1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8])
    assert b.cost < a.cost * (1 - 0.01)
    from planners.constrained import carried_multipliers

    np.testing.assert_allclose(b.problem.multipliers, 1e-8 / problem.task.clearances(b.X[1:]))   # μ/g
    held = solve_constrained(problem, U0=b.U, T0=b.T, tau_starts=(), **carried_multipliers(b, 0))
    assert held.converged and held.cost == pytest.approx(b.cost, rel=1e-6)
    with pytest.raises(ValueError, match="x_start is inside an obstacle"):
        solve_state_barrier(car_problem(1.0, obstacles=[(0.0, 0.0, 0.5)]))


def test_ipopt_warm_from_a_constrained_optimum_stays_there():
    pytest.importorskip("casadi", reason="the NLP reference needs the nlp extra")
    from bo_ddp_gym.tasks import CAR_OBSTACLES
    from planners.constrained import solve_state_barrier
    from planners.nlp import solve_nlp

    problem = car_problem(1.0, obstacles=CAR_OBSTACLES)
    b = solve_state_barrier(problem)
    warm = solve_nlp(problem.task, U0=b.U, T0=b.T, warm=True)
    assert warm.success and warm.cost == pytest.approx(b.cost, rel=1e-6)
    assert problem.task.clearances(warm.X[1:]).min() >= -1e-6
