"""Figures of a plan: controls per step, the τ profile, and the path."""
from __future__ import annotations

import numpy as np


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (every figure here goes to a file)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> None:
    """Lay out, write as PNG (100 dpi) and close."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_plan(result, task, path: str, title: str = "") -> None:
    """Write a PNG with U per step, 𝒯 per step and the path (x-y for the car, 3-D for the quadcopter)."""
    plt = pyplot()
    model = task.model
    fig = plt.figure(figsize=(13, 4))
    ax_u = fig.add_subplot(1, 3, 1)
    steps = np.arange(task.horizon)
    for j, name in enumerate(model.control_names):
        ax_u.step(steps, result.U[:, j], where="post", label=name)
    ax_u.set_xlabel("step k")
    ax_u.set_ylabel("control u_k")
    ax_u.legend(fontsize=8)
    ax_u.grid(alpha=0.3)
    ax_t = fig.add_subplot(1, 3, 2)
    ax_t.bar(steps, 1000 * result.T, width=1.0, color="tab:gray")
    ax_t.set_xlabel("step k")
    ax_t.set_ylabel("τ_k [ms]")
    ax_t.set_ylim(0, 1000 * task.tau_max * 1.05)
    ax_t.grid(alpha=0.3)
    X = result.X
    if model.name == "quadcopter":
        ax_p = fig.add_subplot(1, 3, 3, projection="3d")
        ax_p.plot(X[:, 0], X[:, 1], X[:, 2], color="tab:blue")
        ax_p.scatter(*X[0, :3], color="tab:red", label="start")
        ax_p.scatter(*task.x_target[:3], color="navy", label="target")
        ax_p.set_xlabel("x [m]")
        ax_p.set_ylabel("y [m]")
        ax_p.set_zlabel("z [m]")
    else:
        ax_p = fig.add_subplot(1, 3, 3)
        i, j = (0, 1) if model.name == "car" else (0, 1)
        ax_p.plot(X[:, i], X[:, j], color="tab:blue")
        ax_p.plot(X[0, i], X[0, j], "o", color="tab:red", label="start")
        ax_p.plot(task.x_target[i], task.x_target[j], "o", color="navy", label="target")
        ax_p.set_xlabel(f"{model.state_names[i]}")
        ax_p.set_ylabel(f"{model.state_names[j]}")
        if model.name == "car":
            ax_p.set_aspect("equal")
        ax_p.grid(alpha=0.3)
    ax_p.legend(fontsize=8)
    fig.suptitle(title or f"{model.name}: J = {result.cost:.5g}, energy = {result.energy:.4g}, "
                 f"time = {result.time:.3f} s")
    save_figure(fig, path)
