"""A planar two-link arm in a horizontal plane (the 'reacher' of Todorov & Li's iLQG paper), both joints driven."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym import DynamicsModel


@dataclasses.dataclass(frozen=True)
class TwoLinkArmParams:
    """Li & Todorov (2004)'s arm: upper arm and forearm masses, lengths and inertias, joint friction."""

    m1: float = 1.4
    m2: float = 1.0
    l1: float = 0.30
    l2: float = 0.33
    lc2: float = 0.16
    I1: float = 0.025
    I2: float = 0.045
    friction: float = 0.05     # N·m·s
    max_torque: float = 2.0    # N·m


class TwoLinkArm(DynamicsModel):
    """State [q1, q2, q̇1, q̇2], control [τ1, τ2]: M(q)·q̈ + C(q, q̇)·q̇ + B·q̇ = τ (no gravity: horizontal plane)."""

    name = "two_link_arm"
    state_names = ("q1", "q2", "dq1", "dq2")
    control_names = ("tau1", "tau2")
    Params = TwoLinkArmParams

    def _vector_field(self, x, u):
        q1, q2, d1, d2 = x
        p = self.params
        m2, l1, lc2, I1, I2, b = (sympy.Float(v) for v in (p.m2, p.l1, p.lc2, p.I1, p.I2, p.friction))
        a1 = I1 + I2 + m2 * l1**2
        a2, a3 = m2 * l1 * lc2, I2
        c2, s2 = sympy.cos(q2), sympy.sin(q2)
        M11, M12, M22 = a1 + 2 * a2 * c2, a3 + a2 * c2, a3
        r1 = u[0] + a2 * s2 * (2 * d1 * d2 + d2**2) - b * d1
        r2 = u[1] - a2 * s2 * d1**2 - b * d2
        det = M11 * M22 - M12**2
        return [d1, d2, (M22 * r1 - M12 * r2) / det, (M11 * r2 - M12 * r1) / det]

    x_start = property(lambda self: np.array([0.0, 0.5, 0.0, 0.0]))
    x_target = property(lambda self: np.array([1.5, 1.5, 0.0, 0.0]))
    u_lower = property(lambda self: np.full(2, -self.params.max_torque))
    u_upper = property(lambda self: np.full(2, self.params.max_torque))
