"""The double integrator ẍ = u, |u| ≤ 1: the minimum-time answer is bang-bang and known in closed form."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from bo_ddp_gym import DynamicsModel


@dataclasses.dataclass(frozen=True)
class DoubleIntegratorParams:
    max_accel: float = 1.0   # m/s²


class DoubleIntegrator(DynamicsModel):
    """State [p, v], control [a]: ṗ = v, v̇ = a. Default task [1, 0] → [0, 0] (minimum time 2 s)."""

    name = "double_integrator"
    state_names = ("p", "v")
    control_names = ("a",)
    Params = DoubleIntegratorParams

    def _vector_field(self, x, u):
        return [x[1], u[0]]

    x_start = property(lambda self: np.array([1.0, 0.0]))
    x_target = property(lambda self: np.zeros(2))
    u_lower = property(lambda self: np.array([-self.params.max_accel]))
    u_upper = property(lambda self: np.array([self.params.max_accel]))

    def minimum_time(self, x0) -> float:
        """The bang-bang minimum time from x0 = [p, v] to the origin (Pontryagin; Kirk, Optimal Control
        Theory, sec. 5.3): one switch on the curve p = −v|v|/(2a)."""
        a = self.params.max_accel
        p, v = float(x0[0]) / a, float(x0[1]) / a   # in units where a = 1 (time is unchanged)
        if p > -v * abs(v) / 2:           # above the switching curve: brake with −a first
            return v + 2 * math.sqrt(p + v * v / 2)
        return -v + 2 * math.sqrt(-p + v * v / 2)
