"""Planar quadrotor (Tedrake, Underactuated Robotics, ch. 3): 6 states, 2 bounded thrusts."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym import DynamicsModel


@dataclasses.dataclass(frozen=True)
class PlanarQuadrotorParams:
    mass: float = 1.0          # kg
    arm: float = 0.25          # m, centre to rotor
    inertia: float = 0.0125    # kg·m²
    gravity: float = 9.81
    max_thrust: float = 10.0   # N per rotor (hover 4.905 N)


class PlanarQuadrotor(DynamicsModel):
    """State [x, z, φ, ẋ, ż, φ̇], control [f1, f2] (rotor thrusts, N):
    ẍ = −(f1 + f2)·sin φ/m, z̈ = (f1 + f2)·cos φ/m − g, φ̈ = l·(f2 − f1)/I. Energy about hover (u_ref)."""

    name = "planar_quadrotor"
    state_names = ("x", "z", "phi", "vx", "vz", "omega")
    control_names = ("f1", "f2")
    Params = PlanarQuadrotorParams

    def _vector_field(self, x, u):
        p = self.params
        m, l, inertia, g = (sympy.Float(v) for v in (p.mass, p.arm, p.inertia, p.gravity))
        f1, f2 = u
        phi = x[2]
        return [x[3], x[4], x[5], -(f1 + f2) * sympy.sin(phi) / m, (f1 + f2) * sympy.cos(phi) / m - g,
                l * (f2 - f1) / inertia]

    x_start = property(lambda self: np.zeros(6))
    x_target = property(lambda self: np.array([2.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    u_lower = property(lambda self: np.zeros(2))
    u_upper = property(lambda self: np.full(2, self.params.max_thrust))
    u_ref = property(lambda self: np.full(2, self.params.mass * self.params.gravity / 2))
