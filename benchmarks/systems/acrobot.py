"""Acrobot swing-up (Spong 1995): two links, the motor at the elbow only."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym import DynamicsModel


@dataclasses.dataclass(frozen=True)
class AcrobotParams:
    """Gymnasium's Acrobot-v1 constants (Sutton & Barto: unit masses and lengths, centres of mass at mid-link,
    inertia 1 about the centre of mass, i.e. 1.25 about the joint) with a continuous torque bound of 5 N·m."""

    m1: float = 1.0      # kg
    m2: float = 1.0
    l1: float = 1.0      # m
    lc1: float = 0.5     # m, joint to centre of mass
    lc2: float = 0.5
    I1: float = 1.25     # kg·m², about the joint
    I2: float = 1.25
    gravity: float = 9.8
    max_torque: float = 5.0


class Acrobot(DynamicsModel):
    """State [q1, q2, q̇1, q̇2] (q1 from hanging down, q2 relative to link 1), control [elbow torque].

    M(q)·q̈ + C(q, q̇)·q̇ + G(q) = [0, u] with the manipulator-equation terms of Spong's acrobot (Tedrake,
    Underactuated Robotics, ch. 3), M inverted in closed form. Swing-up: [0, 0, 0, 0] → [π, 0, 0, 0].
    Its swing-up reaches speeds at which an order-4 Taylor step of 0.1 s is far from the flow (the zoo
    plans it with N = 400, τ_max = 25 ms: the same 10 s budget).
    """

    name = "acrobot"
    state_names = ("q1", "q2", "dq1", "dq2")
    control_names = ("torque",)
    Params = AcrobotParams

    def _vector_field(self, x, u):
        q1, q2, d1, d2 = x
        p = self.params
        m1, m2, l1, lc1, lc2, I1, I2, g = (sympy.Float(v) for v in (p.m1, p.m2, p.l1, p.lc1, p.lc2, p.I1, p.I2, p.gravity))
        c2, s2 = sympy.cos(q2), sympy.sin(q2)
        M11 = I1 + I2 + m2 * l1**2 + 2 * m2 * l1 * lc2 * c2
        M12 = I2 + m2 * l1 * lc2 * c2
        M22 = I2
        h = m2 * l1 * lc2 * s2
        # C·q̇ and the gravity torques (q = 0 hanging down)
        b1 = -2 * h * d1 * d2 - h * d2**2 + (m1 * lc1 + m2 * l1) * g * sympy.sin(q1) + m2 * g * lc2 * sympy.sin(q1 + q2)
        b2 = h * d1**2 + m2 * g * lc2 * sympy.sin(q1 + q2)
        r1, r2 = -b1, u[0] - b2
        det = M11 * M22 - M12**2
        return [d1, d2, (M22 * r1 - M12 * r2) / det, (M11 * r2 - M12 * r1) / det]

    x_start = property(lambda self: np.zeros(4))
    x_target = property(lambda self: np.array([np.pi, 0.0, 0.0, 0.0]))
    u_lower = property(lambda self: np.array([-self.params.max_torque]))
    u_upper = property(lambda self: np.array([self.params.max_torque]))
