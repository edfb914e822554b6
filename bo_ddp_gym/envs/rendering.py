"""Frames of the environments (matplotlib): car top-down, quadcopter in 3-D, cart-pole side view, and for
any other model its own `draw(ax, path, target)` hook or a generic view (the x-y(-z) path when the model
names such states, else every state over the steps)."""
from __future__ import annotations

import numpy as np

SIZE_PX = (480, 480)


class Renderer:
    """Draws one frame per call; `draw` returns a uint8 (H, W, 3) array."""

    def __init__(self, model, human: bool = False, obstacles: tuple = ()) -> None:
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.plt = plt
        self.model = model
        self.human = human
        dpi = 80
        if human:
            self.fig = plt.figure(figsize=(SIZE_PX[0] / dpi, SIZE_PX[1] / dpi), dpi=dpi)
        else:
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(SIZE_PX[0] / dpi, SIZE_PX[1] / dpi), dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.painter = _painter(model)
        self.obstacles = tuple(obstacles)
        projection = "3d" if self.painter in (_quadcopter, _position_3d) else None
        self.ax = self.fig.add_subplot(1, 1, 1, projection=projection)

    def draw(self, path: np.ndarray, target: np.ndarray, k: int, horizon: int, time: float) -> np.ndarray:
        ax = self.ax
        ax.clear()
        self.painter(ax, path, target, self.model)
        for ob in self.obstacles:
            _obstacle(ax, ob)
        ax.set_title(f"{self.model.name}  step {k}/{horizon}  t = {time:.2f} s")
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self.plt.pause(0.001)
        return frame

    def close(self) -> None:
        if self.human:
            self.plt.close(self.fig)


def _painter(model):
    """The function that draws `model`: its own hook, the package's picture of a built-in model, or a
    generic view chosen from its state names."""
    if callable(getattr(model, "draw", None)):
        return lambda ax, path, target, m: m.draw(ax, path, target)
    builtin = {"car": _car, "quadcopter": _quadcopter, "cartpole": _cartpole}
    if type(model).__module__.startswith("bo_ddp_gym.models") and model.name in builtin:
        return builtin[model.name]
    names = list(model.state_names)
    if "x" in names and "y" in names:
        return _position_3d if "z" in names else _position_2d
    return _states_over_steps


def _obstacle(ax, ob) -> None:
    """A task obstacle: a grey disc in a 2-D view (the car's x-y), a wireframe sphere in a 3-D one (a general
    state constraint g(x) ≥ 0 is not drawn)."""
    if not hasattr(ob, "center"):
        return
    if hasattr(ax, "set_zlim") and len(ob.center) == 3:
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        cx, cy, cz = ob.center
        r = ob.radius
        ax.plot_wireframe(cx + r * np.cos(u) * np.sin(v), cy + r * np.sin(u) * np.sin(v), cz + r * np.cos(v),
                          color="0.4", linewidth=0.5)
    elif len(ob.center) >= 2:
        import matplotlib.patches as patches

        ax.add_patch(patches.Circle(ob.center[:2], ob.radius, color="0.45", alpha=0.6))


def _position_2d(ax, path, target, model):
    i, j = model.state_names.index("x"), model.state_names.index("y")
    ax.plot(path[:, i], path[:, j], "-", color="tab:blue", lw=1.5, label="path")
    ax.plot(path[0, i], path[0, j], "o", color="tab:red", label="start")
    ax.plot(target[i], target[j], "o", color="navy", ms=9, label="target")
    ax.plot(path[-1, i], path[-1, j], "s", color="tab:orange", ms=8, label=model.name)
    _equal_limits(ax, np.vstack([path[:, [i, j]], target[None, [i, j]]]), pad=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)


def _position_3d(ax, path, target, model):
    idx = [model.state_names.index(c) for c in "xyz"]
    ax.plot(*path[:, idx].T, "-", color="tab:blue", lw=1.5, label="path")
    ax.scatter(*path[0, idx], color="tab:red", label="start")
    ax.scatter(*target[idx], color="navy", s=60, label="target")
    ax.scatter(*path[-1, idx], color="tab:orange", s=60, marker="s", label=model.name)
    _equal_limits(ax, np.vstack([path[:, idx], target[None, idx]]), pad=0.5)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.legend(loc="upper left", fontsize=8)


def _states_over_steps(ax, path, target, model):
    steps = np.arange(len(path))
    for i, name in enumerate(model.state_names):
        color = f"C{i % 10}"
        ax.plot(steps, path[:, i], "-", color=color, lw=1.5, label=name)
        ax.axhline(target[i], color=color, ls="--", lw=0.8)
    ax.set_xlabel("step")
    ax.set_ylabel("state (dashed: target)")
    ax.legend(loc="best", fontsize=8, ncol=2)
    ax.grid(alpha=0.3)


def _equal_limits(ax, points: np.ndarray, pad: float) -> None:
    """Axis limits of one common span around `points` (k, 2 or 3), so that the scene is not distorted."""
    lo, hi = points.min(0) - pad, points.max(0) + pad
    c, r = (lo + hi) / 2, max(hi - lo) / 2
    setters = (ax.set_xlim, ax.set_ylim, getattr(ax, "set_zlim", None))
    for i in range(points.shape[1]):
        setters[i](c[i] - r, c[i] + r)


def _car(ax, path, target, model):
    x, y, phi = path[-1, 0], path[-1, 1], path[-1, 2]
    ax.plot(path[:, 0], path[:, 1], "-", color="tab:blue", lw=1.5, label="path")
    ax.plot(path[0, 0], path[0, 1], "o", color="tab:red", label="start")
    ax.plot(target[0], target[1], "o", color="navy", ms=9, label="target")
    ax.arrow(target[0], target[1], 0.3 * np.sin(target[2]), 0.3 * np.cos(target[2]), color="navy", width=0.01)
    # the car: a triangle pointing along the heading (φ from north towards east)
    fwd = np.array([np.sin(phi), np.cos(phi)])
    side = np.array([fwd[1], -fwd[0]])
    pts = np.array([[x, y] + 0.25 * fwd, [x, y] - 0.12 * fwd + 0.1 * side, [x, y] - 0.12 * fwd - 0.1 * side])
    ax.fill(pts[:, 0], pts[:, 1], color="tab:orange", label="car")
    _equal_limits(ax, np.vstack([path[:, :2], target[None, :2]]), pad=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)


def _rotation(phi, th, psi):
    c, s = np.cos, np.sin
    return np.array([
        [c(psi) * c(th), c(psi) * s(th) * s(phi) - s(psi) * c(phi), c(psi) * s(th) * c(phi) + s(psi) * s(phi)],
        [s(psi) * c(th), s(psi) * s(th) * s(phi) + c(psi) * c(phi), s(psi) * s(th) * c(phi) - c(psi) * s(phi)],
        [-s(th), c(th) * s(phi), c(th) * c(phi)],
    ])


def _quadcopter(ax, path, target, model):
    p = path[-1]
    ax.plot(path[:, 0], path[:, 1], path[:, 2], "-", color="tab:blue", lw=1.5, label="path")
    ax.scatter(*path[0, :3], color="tab:red", label="start")
    ax.scatter(*target[:3], color="navy", s=60, label="target")
    R = _rotation(*p[3:6])
    arm = 0.3
    for body, color in [((arm, 0, 0), "k"), ((0, arm, 0), "tab:orange")]:
        d = R @ np.array(body)
        ax.plot(*np.stack([p[:3] - d, p[:3] + d]).T, color=color, lw=3)
    up = R @ np.array([0, 0, 0.2])
    ax.plot(*np.stack([p[:3], p[:3] + up]).T, color="tab:green", lw=1.5)
    _equal_limits(ax, np.vstack([path[:, :3], target[None, :3]]), pad=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)


def _cartpole(ax, path, target, model):
    from matplotlib.patches import Rectangle

    x, th = path[-1, 0], path[-1, 1]
    length = 2 * model.params.half_length  # the full pole
    ax.axhline(0.0, color="gray", lw=1)
    ax.add_patch(Rectangle((x - 0.25, -0.1), 0.5, 0.2, color="tab:orange"))
    tip = np.array([x + length * np.sin(th), length * np.cos(th)])
    ax.plot([x, tip[0]], [0, tip[1]], color="tab:brown", lw=4)
    tips = np.stack([path[:, 0] + length * np.sin(path[:, 1]), length * np.cos(path[:, 1])], 1)
    ax.plot(tips[:, 0], tips[:, 1], "-", color="tab:blue", lw=1, alpha=0.6, label="pole tip path")
    ax.plot(target[0] + length * np.sin(target[1]), length * np.cos(target[1]), "o", color="navy", ms=9,
            label="target tip")
    ax.set_xlim(x - 2 * length - 0.5, x + 2 * length + 0.5)
    ax.set_ylim(-1.5 * length, 1.5 * length)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.legend(loc="lower right", fontsize=8)
