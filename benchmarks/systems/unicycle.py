"""Unicycle (Dubins-type car with speed control): the parallel-parking problem of ALTRO's benchmarks."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym import DynamicsModel


@dataclasses.dataclass(frozen=True)
class UnicycleParams:
    max_speed: float = 1.0     # m/s, forwards and backwards
    max_turn: float = 1.5      # rad/s


class Unicycle(DynamicsModel):
    """State [x, y, θ], control [v, ω]: ẋ = v·cos θ, ẏ = v·sin θ, θ̇ = ω. Default task: park 1 m sideways."""

    name = "unicycle"
    state_names = ("x", "y", "theta")
    control_names = ("v", "omega")
    Params = UnicycleParams

    def _vector_field(self, x, u):
        v, w = u
        return [v * sympy.cos(x[2]), v * sympy.sin(x[2]), w]

    x_start = property(lambda self: np.zeros(3))
    x_target = property(lambda self: np.array([0.0, 1.0, 0.0]))
    u_lower = property(lambda self: -np.array([self.params.max_speed, self.params.max_turn]))
    u_upper = property(lambda self: np.array([self.params.max_speed, self.params.max_turn]))
