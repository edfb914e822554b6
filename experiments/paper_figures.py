"""The paper's Figures 2-4 from this implementation."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bo_ddp_gym import TaylorFlow
from bo_ddp_gym.models import CartPole
from planners.problem import car_problem, quadcopter_problem
from planners.plotting import pyplot, save_figure
from planners.solver import solve


def _label(r: float) -> str:
    return "∞" if math.isinf(r) else f"{r:g}"


def fig2(out: Path, sequences: int = 40, N: int = 100, tau: float = 0.05, seed: int = 0) -> dict:
    """Histograms of ‖F_u‖, ‖F_τ‖, ‖F_uu‖, ‖F_ττ‖ along cart-pole rollouts with random inputs, τ = 50 ms."""
    model = CartPole()
    flow = TaylorFlow(model, 4)
    rng = np.random.default_rng(seed)
    n, m = model.n, model.m
    norms = {"F_u": [], "F_τ": [], "F_uu": [], "F_ττ": []}
    T = np.full(N, tau)
    for _ in range(sequences):
        U = rng.uniform(model.u_lower, model.u_upper, (N, m))
        X = flow.rollout(model.x_start, U, T)
        _, Fz, Fzz = flow.derivatives(X[:-1], U, T)
        norms["F_u"] += list(np.linalg.norm(Fz[:, :, n], axis=1))
        norms["F_τ"] += list(np.linalg.norm(Fz[:, :, -1], axis=1))
        norms["F_uu"] += list(np.linalg.norm(Fzz[:, :, n, n], axis=1))
        norms["F_ττ"] += list(np.linalg.norm(Fzz[:, :, -1, -1], axis=1))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    all_vals = np.concatenate([np.array(v) for v in norms.values()])
    bins = np.logspace(np.log10(max(all_vals[all_vals > 0].min(), 1e-12)), np.log10(all_vals.max()), 60)
    for name, vals in norms.items():
        ax.hist(np.maximum(vals, bins[0]), bins=bins, alpha=0.6, label=f"‖{name}‖ (median {np.median(vals):.2g})")
    ax.set_xscale("log")
    ax.set_xlabel("ℓ² norm over the state (units of the state per unit of u or τ)")
    ax.set_ylabel("count (steps)")
    ax.set_title(f"Fig. 2: cart-pole, τ = {1000 * tau:g} ms, N = {N}, {sequences} random input sequences")
    ax.legend(fontsize=8)
    save_figure(fig, out / "fig2.png")
    return {k: {"median": float(np.median(v)), "mean": float(np.mean(v)), "max": float(np.max(v))} for k, v in norms.items()}


def _controls_figure(results: dict, title: str, path: Path, ylabel: str) -> None:
    plt = pyplot()
    rows = len(results)
    fig, axes = plt.subplots(rows, 2, figsize=(11, 2.4 * rows), squeeze=False)
    for (label, (res, names)), (ax_u, ax_t) in zip(results.items(), axes):
        steps = np.arange(len(res.T))
        for j, name in enumerate(names):
            ax_u.step(steps, res.U[:, j], where="post", label=name, lw=1.2)
        ax_u.set_ylabel(ylabel)
        ax_u.set_title(f"{label}: U", fontsize=9)
        ax_u.legend(fontsize=7, ncol=len(names))
        ax_t.bar(steps, 1000 * res.T, width=1.0, color="tab:gray")
        ax_t.set_ylabel("τ_k [ms]")
        ax_t.set_title(f"{label}: T (Σ τ = {res.time:.2f} s)", fontsize=9)
        for ax in (ax_u, ax_t):
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("step k")
    fig.suptitle(title)
    save_figure(fig, path)


def fig3(out: Path, ratios=(0.0, 1.0, math.inf), max_iter: int = 1000) -> dict:
    """Car: U and 𝒯 per step for w_t/w_e ∈ {0, 1, ∞} (rows), and the paths."""
    results, summary = {}, {}
    for r in ratios:
        p = car_problem(r)
        res = solve(p, U0=np.zeros((p.task.horizon, 2)), max_iter=max_iter)
        results[f"w_t/w_e = {_label(r)}"] = (res, ["u_φ [rad/s]", "u_v [m/s²]"])
        summary[_label(r)] = {"J": res.cost, "energy": res.energy, "time": res.time}
    _controls_figure(results, "Fig. 3a: car, BO-DDP", out / "fig3a.png", "u")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    for label, (res, _) in results.items():
        ax.plot(res.X[:, 0], res.X[:, 1], label=f"{label} (T = {res.time:.2f} s)")
    ax.plot(0, 0, "o", color="tab:red", label="start")
    ax.plot(2, 3, "o", color="navy", label="target")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 3b: car paths")
    save_figure(fig, out / "fig3b.png")
    return summary


def fig4(out: Path, ratios=(0.0, math.inf), max_iter: int = 1000) -> dict:
    """Quadcopter: the warm start (eq. 10) and w_t/w_e ∈ {0, ∞}: U, T and the 3-D paths."""
    names = ["u1", "u2", "u3", "u4"]
    results, summary = {}, {}
    for i, r in enumerate(ratios):
        res = solve(quadcopter_problem(r), warm_start=True, max_iter=max_iter)
        if i == 0:
            results["warm start (eq. 10)"] = (res.warm_start, names)
        results[f"w_t/w_e = {_label(r)}"] = (res, names)
        summary[_label(r)] = {"J": res.cost, "energy": res.energy, "time": res.time}
    _controls_figure(results, "Fig. 4a: quadcopter, BO-DDP (rotor speeds)", out / "fig4a.png", "u [rad/s]")
    plt = pyplot()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for label, (res, _) in results.items():
        ax.plot(res.X[:, 0], res.X[:, 1], res.X[:, 2], label=f"{label} (T = {res.time:.2f} s)")
    ax.scatter(0, 0, 0, color="tab:red", label="start")
    ax.scatter(1, 3, 2, color="navy", label="target")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 4b: quadcopter paths")
    save_figure(fig, out / "fig4b.png")
    return summary
