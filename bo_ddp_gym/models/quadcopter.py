"""The quadcopter of the paper's Sec. V-B (T. Luukkonen, "Modelling and control of quadcopter", 2011)."""
from __future__ import annotations

import dataclasses

import numpy as np
import sympy

from bo_ddp_gym.models.base import DynamicsModel


@dataclasses.dataclass(frozen=True)
class QuadcopterParams:
    """Luukkonen's constants (SI units); `drag` is the linear drag (A_x, A_y, A_z) in kg/s, off by default."""

    mass: float = 0.468
    arm_length: float = 0.225
    thrust_coeff: float = 2.980e-6
    drag_torque_coeff: float = 1.140e-7
    Ixx: float = 4.856e-3
    Iyy: float = 4.856e-3
    Izz: float = 8.801e-3
    gravity: float = 9.81
    drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    min_speed: float = 600.0
    max_speed: float = 650.0


class Quadcopter(DynamicsModel):
    """Quadcopter with 12 states [x, y, z, φ, θ, ψ, ẋ, ẏ, ż, p, q, r] and 4 rotor speeds u_i.

    ZYX Euler angles η = (φ, θ, ψ), body rates ν = (p, q, r), c· = cos, s· = sin, t· = tan::

        T   = k·Σ u_i²                                  (thrust along body z)
        τ_B = (l·k·(u4² − u2²), l·k·(u3² − u1²), b·(u1² − u2² + u3² − u4²))
        R   = [[cψcθ, cψsθsφ − sψcφ, cψsθcφ + sψsφ],
               [sψcθ, sψsθsφ + cψcφ, sψsθcφ − cψsφ],
               [−sθ,  cθsφ,           cθcφ         ]]
        m·(ẍ, ÿ, z̈) = (0, 0, −m·g) + R·(0, 0, T) − A·(ẋ, ẏ, ż)
        η̇ = W⁻¹·ν,  W⁻¹ = [[1, sφ·tθ, cφ·tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]
        I·ν̇ = τ_B − ν × (I·ν)                            (rotor gyroscopic term omitted)

    The vector field has the paper's form f_d(x) + Σ f_i(x)·u_i². Bounds 600 ≤ u_i ≤ 650 (rad/s as in
    the thesis; the paper calls them rpm); hover speed u_hov = sqrt(m·g/(4k)) ≈ 620.6. Start at rest at
    the origin, target hovering at (1, 3, 2). Drag defaults to 0, which makes the paper's Table III
    reachable.
    """

    name = "quadcopter"
    state_names = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "p", "q", "r")
    control_names = ("u1", "u2", "u3", "u4")
    Params = QuadcopterParams

    def control_features(self, u):
        """w_i = u_i²: the dynamics are affine in the squared rotor speeds (the paper's form)."""
        return [ui**2 for ui in u]

    def _vector_field(self, x, u):
        return self._vector_field_of_features(x, self.control_features(u))

    def _vector_field_of_features(self, x, w2):
        P = self.params
        F = sympy.Float
        _, _, _, phi, th, psi, vx, vy, vz, p, q, r = x
        k, l, b, m, g = F(P.thrust_coeff), F(P.arm_length), F(P.drag_torque_coeff), F(P.mass), F(P.gravity)
        Ixx, Iyy, Izz = F(P.Ixx), F(P.Iyy), F(P.Izz)
        Ax, Ay, Az = (F(a) for a in P.drag)
        cf, sf, ct, st, cp, sp = sympy.cos(phi), sympy.sin(phi), sympy.cos(th), sympy.sin(th), sympy.cos(psi), sympy.sin(psi)
        thrust = k * sum(w2)
        tau_phi = l * k * (w2[3] - w2[1])
        tau_theta = l * k * (w2[2] - w2[0])
        tau_psi = b * (w2[0] - w2[1] + w2[2] - w2[3])
        ax = thrust / m * (cp * st * cf + sp * sf) - Ax * vx / m
        ay = thrust / m * (sp * st * cf - cp * sf) - Ay * vy / m
        az = -g + thrust / m * (ct * cf) - Az * vz / m
        phi_dot = p + sf * sympy.tan(th) * q + cf * sympy.tan(th) * r
        th_dot = cf * q - sf * r
        psi_dot = sf / ct * q + cf / ct * r
        p_dot = ((Iyy - Izz) * q * r + tau_phi) / Ixx
        q_dot = ((Izz - Ixx) * p * r + tau_theta) / Iyy
        r_dot = ((Ixx - Iyy) * p * q + tau_psi) / Izz
        return [vx, vy, vz, phi_dot, th_dot, psi_dot, ax, ay, az, p_dot, q_dot, r_dot]

    @property
    def hover_speed(self) -> float:
        """Rotor speed at which the four rotors together carry the weight: sqrt(m·g/(4k))."""
        P = self.params
        return float(np.sqrt(P.mass * P.gravity / (4.0 * P.thrust_coeff)))

    @property
    def x_start(self) -> np.ndarray:
        return np.zeros(12)

    @property
    def x_target(self) -> np.ndarray:
        x = np.zeros(12)
        x[:3] = (1.0, 3.0, 2.0)
        return x

    @property
    def u_lower(self) -> np.ndarray:
        return np.full(4, self.params.min_speed)

    @property
    def u_upper(self) -> np.ndarray:
        return np.full(4, self.params.max_speed)

    @property
    def u_ref(self) -> np.ndarray:
        return np.full(4, self.hover_speed)
