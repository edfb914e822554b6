"""Per-episode obstacle layouts of the envs (`randomize_obstacles=True`): draw them, observe them, check them.

The task's obstacles are the nominal layout: J balls over the same position states (the car's x, y; the
quadcopter's x, y, z). A randomized episode draws each ball's center uniformly within ±OBSTACLE_SPREAD of
its nominal center (per coordinate) and its radius uniformly in RADIUS_SCALE × the nominal radius, and
draws again until the episode's start and target lie at least CLEAR_MARGIN outside every ball (a plan
cannot start inside an obstacle, and a target inside one cannot be reached). The observation then ends
with, per obstacle, its center relative to the vehicle's position and its radius: [c_j − p, r_j].
"""
from __future__ import annotations

import numpy as np

from bo_ddp_gym.tasks import Obstacle, Task

OBSTACLE_SPREAD = 0.3          # ± per coordinate around the nominal center
RADIUS_SCALE = (0.75, 1.25)    # × the nominal radius
CLEAR_MARGIN = 0.1             # the start and the target at least this far outside every ball
MAX_DRAWS = 1000


def check_randomizable(task: Task) -> None:
    """randomize_obstacles needs a nominal layout of balls over one set of position states."""
    obs = task.obstacles
    if not obs:
        raise ValueError("randomize_obstacles=True needs the task's obstacles as the nominal layout; give obstacles=[...] "
                         "(e.g. bo_ddp_gym.tasks.CAR_OBSTACLES) or use BODDP-CarObstacles-v0 / BODDP-QuadcopterObstacles-v0")
    if not all(isinstance(o, Obstacle) for o in obs) or len({o.indices for o in obs}) != 1:
        raise ValueError(f"randomize_obstacles=True needs balls over the same position states, got {obs}")


class Layouts:
    """The obstacle layouts of K envs: centers (K, J, d) and radii (K, J) over the task's position states
    `indices` (d of them); every env starts with the task's (nominal) layout."""

    def __init__(self, task: Task, num_envs: int) -> None:
        check_randomizable(task)
        self.indices = list(task.obstacles[0].indices)
        self.nominal_centers = np.array([o.center for o in task.obstacles], dtype=np.float64)   # (J, d)
        self.nominal_radii = np.array([o.radius for o in task.obstacles], dtype=np.float64)     # (J,)
        self.centers = np.tile(self.nominal_centers, (num_envs, 1, 1))
        self.radii = np.tile(self.nominal_radii, (num_envs, 1))

    @property
    def feature_size(self) -> int:
        """Observation entries the layouts add: J·(d + 1)."""
        J, d = self.nominal_centers.shape
        return J * (d + 1)

    def obstacles(self, i: int) -> tuple:
        """Env i's layout as Obstacle objects (what a planner takes)."""
        return tuple(Obstacle(tuple(c), float(r), tuple(self.indices)) for c, r in zip(self.centers[i], self.radii[i]))

    def set(self, i: int, obstacles, start: np.ndarray, target: np.ndarray, model) -> None:
        """Env i's layout from the reset option "obstacles": Obstacle objects or (cx, cy[, cz], r) specs,
        as many as the nominal layout and over the same states, the start and target outside each."""
        given = [o if isinstance(o, Obstacle) else Obstacle.from_spec(model, o) for o in obstacles]
        J = len(self.nominal_radii)
        if len(given) != J or any(list(o.indices) != self.indices for o in given):
            raise ValueError(f"options['obstacles'] must give {J} obstacles over the states {self.indices} (the env's "
                             f"observation has room for those), got {given}")
        centers = np.array([o.center for o in given])
        radii = np.array([o.radius for o in given])
        bad = self._blocked(centers, radii, start, target, 0.0)
        if bad is not None:
            raise ValueError(f"options['obstacles']: the episode's {bad[0]} {bad[1]} lies inside obstacle {bad[2]} "
                             f"(center {centers[bad[2]]}, radius {radii[bad[2]]})")
        self.centers[i], self.radii[i] = centers, radii

    def draw(self, i: int, rng: np.random.Generator, start: np.ndarray, target: np.ndarray) -> None:
        """A random layout for env i (module docstring), redrawn until start and target are clear of it."""
        lo, hi = RADIUS_SCALE
        for _ in range(MAX_DRAWS):
            centers = self.nominal_centers + rng.uniform(-OBSTACLE_SPREAD, OBSTACLE_SPREAD, self.nominal_centers.shape)
            radii = self.nominal_radii * rng.uniform(lo, hi, self.nominal_radii.shape)
            if self._blocked(centers, radii, start, target, CLEAR_MARGIN) is None:
                self.centers[i], self.radii[i] = centers, radii
                return
        raise RuntimeError(f"no obstacle layout in {MAX_DRAWS} draws leaves the start {start[self.indices]} and the target "
                           f"{target[self.indices]} {CLEAR_MARGIN} outside every obstacle (nominal centers "
                           f"{self.nominal_centers.tolist()}, radii {self.nominal_radii.tolist()})")

    def _blocked(self, centers, radii, start, target, margin: float):
        """(which, position, obstacle index) of the first of start/target within margin of a ball, else None."""
        for name, x in (("start", start), ("target", target)):
            dist = np.linalg.norm(np.asarray(x)[self.indices] - centers, axis=1)
            inside = np.flatnonzero(dist < radii + margin)
            if inside.size:
                return name, np.asarray(x)[self.indices], int(inside[0])
        return None

    def clearances(self, states: np.ndarray) -> np.ndarray:
        """‖p − c_j‖² − r_j² per env and obstacle: states (K, n) → (K, J), ≥ 0 outside."""
        d = states[:, None, self.indices] - self.centers
        return np.einsum("kjd,kjd->kj", d, d) - self.radii ** 2

    def features(self, states: np.ndarray, rows=slice(None)) -> np.ndarray:
        """The observation's obstacle entries of envs `rows`: per obstacle [c_j − p, r_j], (K, J·(d+1))."""
        rel = self.centers[rows] - states[:, None, self.indices]
        return np.concatenate([rel, self.radii[rows][:, :, None]], axis=2).reshape(len(states), -1)


def decode(row_features: np.ndarray, position: np.ndarray, indices: list, count: int) -> tuple:
    """The obstacles an observation's layout entries describe (the inverse of Layouts.features for one row):
    features (J·(d+1),) and the vehicle's position p (d,) → J Obstacle objects."""
    f = np.asarray(row_features, dtype=np.float64).reshape(count, len(indices) + 1)
    return tuple(Obstacle(tuple(position + f[j, :-1]), float(f[j, -1]), tuple(indices)) for j in range(count))
