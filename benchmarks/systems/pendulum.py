"""Damped pendulum swing-up (the tutorial's system; Atkeson's and ALTRO's first benchmark)."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym import DynamicsModel


@dataclasses.dataclass(frozen=True)
class PendulumParams:
    mass: float = 1.0        # kg, at the end of a massless rod
    length: float = 1.0      # m
    damping: float = 0.1     # 1/s
    gravity: float = 9.81    # m/s²
    max_torque: float = 3.0  # N·m: below m·g·l = 9.81 N·m, so the swing-up has to pump


class Pendulum(DynamicsModel):
    """State [θ, ω] (θ = 0 hanging down), control [torque]: θ̈ = −(g/l)·sin θ − b·θ̇ + u/(m·l²)."""

    name = "pendulum"
    state_names = ("theta", "omega")
    control_names = ("torque",)
    Params = PendulumParams

    def _vector_field(self, x, u):
        theta, omega = x
        p = self.params
        g_l, b, inertia = sympy.Float(p.gravity / p.length), sympy.Float(p.damping), sympy.Float(p.mass * p.length**2)
        return [omega, -g_l * sympy.sin(theta) - b * omega + u[0] / inertia]

    x_start = property(lambda self: np.array([0.0, 0.0]))        # hanging, at rest
    x_target = property(lambda self: np.array([np.pi, 0.0]))     # upright, at rest
    u_lower = property(lambda self: np.array([-self.params.max_torque]))
    u_upper = property(lambda self: np.array([self.params.max_torque]))
