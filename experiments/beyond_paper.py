"""Past the paper: the energy-time Pareto front, fixed-rate execution of an uneven plan, and a
warm-started time horizon (the two open points of the paper's conclusion)."""
from __future__ import annotations

import math
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import bo_ddp_gym  # noqa: F401
from planners.problem import car_problem, quadcopter_problem
from planners.plotting import pyplot, save_figure
from planners.solver import solve


def pareto(out: Path, systems=("car", "quadcopter"), points: int = 9, with_nlp: bool = True, horizon: int | None = None,
           max_iter: int = 1000, nlp_systems=("car", "quadcopter")) -> dict:
    """Log-spaced w_t/w_e, each solve warm-started from its neighbour (continuation, increasing ratio);
    the NLP (from the BO-DDP plan, wall-time limited) gives the reference points."""
    ranges = {"car": (0.03, 30.0), "quadcopter": (1.0, 3000.0)}
    result = {}
    plt = pyplot()
    fig, axes = plt.subplots(1, len(systems), figsize=(6 * len(systems), 4.2), squeeze=False)
    for ax, system in zip(axes[0], systems):
        make = car_problem if system == "car" else quadcopter_problem
        ratios = np.geomspace(*ranges[system], points)
        prev, rows = None, []
        for r in ratios:
            p = make(float(r), **({"horizon": horizon} if horizon else {}))
            kw = {"U0": prev.U, "T0": prev.T} if prev is not None else {"warm_start": system == "quadcopter"}
            res = solve(p, max_iter=max_iter, **kw)
            row = {"ratio": float(r), "J": res.cost, "energy": res.energy, "time": res.time,
                   "iterations": res.iterations, "solve_time_s": res.solve_time_s}
            if with_nlp and system in nlp_systems:
                from planners.nlp import solve_nlp

                nlp = solve_nlp(p.task, U0=res.U, T0=res.T, max_wall_time=30 if system == "car" else 45)
                row.update(nlp_J=nlp.cost, nlp_energy=nlp.energy, nlp_time=nlp.time)
            rows.append(row)
            prev = res
        result[system] = rows
        ax.plot([r["time"] for r in rows], [r["energy"] for r in rows], "o-", label="BO-DDP (continuation)")
        for r in rows:
            ax.annotate(f"{r['ratio']:.3g}", (r["time"], r["energy"]), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        if rows and "nlp_J" in rows[0]:
            ax.plot([r["nlp_time"] for r in rows], [r["nlp_energy"] for r in rows], "x", color="k", ms=8,
                    label="NLP optimum (IPOPT)")
        ax.set_xlabel("time Σ τ [s]")
        ax.set_ylabel("energy Σ (u − u_ref)ᵀ(u − u_ref)·τ")
        ax.set_yscale("log")
        ax.set_title(f"{system}: energy-time front (labels: w_t/w_e)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_figure(fig, out / "pareto.png")
    return result


def zero_order_hold(res, dt: float):
    """Resample an uneven plan onto a fixed grid t_j = j·dt: the control active at t_j, the planned state
    at the start of that plan step, and the gain of that step (for feedback tracking)."""
    t_edges = np.concatenate([[0.0], np.cumsum(res.T)])
    M = int(math.ceil(t_edges[-1] / dt - 1e-9))
    idx = np.searchsorted(t_edges, np.arange(M) * dt, side="right") - 1
    idx = np.clip(idx, 0, len(res.T) - 1)
    while res.T[idx].min() == 0.0 and np.any(res.T[idx] == 0.0):  # never pick a zero-length step
        idx = np.where(res.T[idx] == 0.0, np.minimum(idx + 1, len(res.T) - 1), idx)
    return M, idx


def fixed_rate(out: Path, rate_hz: float = 50.0, ratios=(0.0, 1.0, 3.0), max_iter: int = 1000) -> list[dict]:
    """Execute the uneven car plan at a fixed rate (ZOH), tracked with the DDP feedback law on the exact
    plant, and compare J and terminal error with the uneven plan on the same plant."""
    dt = 1.0 / rate_hz
    rows = []
    for r in ratios:
        p = car_problem(r)
        res = solve(p, U0=np.zeros((p.task.horizon, 2)), max_iter=max_iter)
        task = p.task
        # the uneven plan, open loop, on the exact plant
        env = gym.make("BODDP-Car-v0", w_t_over_w_e=r, integrator="exact")
        env.reset()
        R_plan = sum(env.step(np.r_[u, t])[1] for u, t in zip(res.U, res.T))
        M, idx = zero_order_hold(res, dt)
        # fixed-rate execution: one env step per tick, feedback on the planned state interpolated at the tick
        env = gym.make("BODDP-Car-v0", w_t_over_w_e=r, integrator="exact", horizon=M, tau_max=max(dt, task.tau_max))
        env.reset()
        flow = p.flow
        t_edges = np.concatenate([[0.0], np.cumsum(res.T)])
        R = 0.0
        for j in range(M):
            k = idx[j]
            x_ref = flow.step(res.X[k], res.U[k], j * dt - t_edges[k])  # the plan's state at this tick
            x = env.unwrapped.state
            u = np.clip(res.U[k] + res.K[k, :-1] @ (x - x_ref), task.u_lower, task.u_upper)
            R += env.step(np.r_[u, dt])[1]
        err = env.unwrapped.state - task.x_target
        rows.append({"ratio": r, "rate_hz": rate_hz, "plan_J": res.cost, "uneven_exact_J": -R_plan,
                     "fixed_rate_J": -R, "fixed_rate_steps": M, "fixed_rate_time": M * dt,
                     "uneven_terminal_error": res.terminal_error, "fixed_rate_terminal_error": float(np.linalg.norm(err))})
    return rows


def warm_horizon(out: Path, max_iter: int = 1000) -> list[dict]:
    """Initialize U and 𝒯 (not only U) from a cheaper solve: a coarser horizon (N/2, each step split in
    two) or the neighbouring ratio; report iterations and time against the cold start."""
    rows = []
    for r in (0.33, 1.0, 3.0):
        full = car_problem(r)
        N = full.task.horizon
        t0 = time.perf_counter()
        cold = solve(full, U0=np.zeros((N, 2)), max_iter=max_iter)
        t_cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        coarse = solve(car_problem(r, horizon=N // 2, tau_max=2 * full.task.tau_max, tau_trust=2 * full.task.tau_trust),
                       U0=np.zeros((N // 2, 2)), max_iter=max_iter)
        U0, T0 = np.repeat(coarse.U, 2, axis=0), np.repeat(coarse.T / 2, 2)
        warm = solve(full, U0=U0, T0=T0, max_iter=max_iter)
        t_warm = time.perf_counter() - t0
        neighbour = solve(car_problem(r / 3), U0=np.zeros((N, 2)), max_iter=max_iter)
        t0 = time.perf_counter()
        from_neighbour = solve(full, U0=neighbour.U, T0=neighbour.T, max_iter=max_iter)
        t_nb = time.perf_counter() - t0
        rows.append({"ratio": r, "cold_J": cold.cost, "cold_iterations": cold.iterations, "cold_s": t_cold,
                     "coarse_iterations": coarse.iterations, "coarse_warm_J": warm.cost,
                     "coarse_warm_iterations": warm.iterations, "coarse_total_s": t_warm,
                     "neighbour_ratio": r / 3, "neighbour_warm_J": from_neighbour.cost,
                     "neighbour_warm_iterations": from_neighbour.iterations, "neighbour_s": t_nb})
    return rows
