"""The cart-pendulum used for the paper's Fig. 2 (a horizontal force on the cart)."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym.models.base import DynamicsModel


@dataclasses.dataclass(frozen=True)
class CartPoleParams:
    """Gymnasium's classic-control CartPole constants (Barto, Sutton & Anderson 1983; Florian 2007)."""

    mass_cart: float = 1.0
    mass_pole: float = 0.1
    half_length: float = 0.5
    gravity: float = 9.8
    max_force: float = 10.0


class CartPole(DynamicsModel):
    """Frictionless cart-pole, state [x, θ, ẋ, θ̇], control [F] (force on the cart, N).

    θ = 0 is upright. With M = m_c + m_p, l the half pole length and
    a = (F + m_p·l·θ̇²·sin θ)/M::

        θ̈ = (g·sin θ − cos θ·a) / (l·(4/3 − m_p·cos²θ/M))
        ẍ = a − m_p·l·θ̈·cos θ/M

    Parameters are Gymnasium's CartPole (m_c = 1 kg, m_p = 0.1 kg, l = 0.5 m, g = 9.8 m/s²),
    |F| ≤ 10 N. Swing-up task: start hanging down at rest [0, π, 0, 0], target upright [0, 0, 0, 0].
    """

    name = "cartpole"
    state_names = ("x", "theta", "x_dot", "theta_dot")
    control_names = ("force",)
    Params = CartPoleParams

    def _vector_field(self, x, u):
        p = self.params
        _, th, xd, thd = x
        (force,) = u
        total = sympy.Float(p.mass_cart + p.mass_pole)
        mp, l, g = sympy.Float(p.mass_pole), sympy.Float(p.half_length), sympy.Float(p.gravity)
        a = (force + mp * l * thd**2 * sympy.sin(th)) / total
        thdd = (g * sympy.sin(th) - sympy.cos(th) * a) / (l * (sympy.Rational(4, 3) - mp * sympy.cos(th) ** 2 / total))
        xdd = a - mp * l * thdd * sympy.cos(th) / total
        return [xd, thd, xdd, thdd]

    @property
    def x_start(self) -> np.ndarray:
        return np.array([0.0, np.pi, 0.0, 0.0])

    @property
    def x_target(self) -> np.ndarray:
        return np.zeros(4)

    @property
    def u_lower(self) -> np.ndarray:
        return np.array([-self.params.max_force])

    @property
    def u_upper(self) -> np.ndarray:
        return np.array([self.params.max_force])
