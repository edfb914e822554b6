"""The planar car of the paper's Sec. V-A."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym.models.base import DynamicsModel


@dataclasses.dataclass(frozen=True)
class CarParams:
    """Bounds of the car (the paper's values). The kinematic model itself has no physical constants."""

    max_steer_rate: float = float(np.pi / 2)
    max_accel: float = 2.0


class Car(DynamicsModel):
    """Kinematic car, state [x, y, φ, v], controls [u_φ, u_v] (paper Sec. V-A)::

        ẋ = v·sin φ,   ẏ = v·cos φ,   φ̇ = u_φ·v,   v̇ = u_v

    φ is the heading measured from north (the +y axis) towards east (+x).
    Bounds |u_φ| ≤ π/2, |u_v| ≤ 2; start [0, 0, 0, 0] (at rest, facing north), target [2, 3, π/2, 0]
    (stopped at (2, 3), facing east).
    """

    name = "car"
    state_names = ("x", "y", "phi", "v")
    control_names = ("u_phi", "u_v")
    Params = CarParams

    def _vector_field(self, x, u):
        _, _, phi, v = x
        u_phi, u_v = u
        return [v * sympy.sin(phi), v * sympy.cos(phi), u_phi * v, u_v]

    @property
    def x_start(self) -> np.ndarray:
        return np.zeros(4)

    @property
    def x_target(self) -> np.ndarray:
        return np.array([2.0, 3.0, np.pi / 2, 0.0])

    @property
    def u_lower(self) -> np.ndarray:
        return -self.u_upper

    @property
    def u_upper(self) -> np.ndarray:
        return np.array([self.params.max_steer_rate, self.params.max_accel])
