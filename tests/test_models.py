import dataclasses
import pickle

import numpy as np
import pytest

from bo_ddp_gym.integrators.build import vector_field_function
from bo_ddp_gym.models import Car, CartPole, Quadcopter, make_model


def quad_reference(x, u, P):
    """Luukkonen's equations written out independently, with explicit matrices."""
    phi, th, psi = x[3:6]
    v, w = x[6:9], x[9:12]
    c, s, t = np.cos, np.sin, np.tan
    R = np.array([
        [c(psi) * c(th), c(psi) * s(th) * s(phi) - s(psi) * c(phi), c(psi) * s(th) * c(phi) + s(psi) * s(phi)],
        [s(psi) * c(th), s(psi) * s(th) * s(phi) + c(psi) * c(phi), s(psi) * s(th) * c(phi) - c(psi) * s(phi)],
        [-s(th), c(th) * s(phi), c(th) * c(phi)],
    ])
    Winv = np.array([[1, s(phi) * t(th), c(phi) * t(th)], [0, c(phi), -s(phi)], [0, s(phi) / c(th), c(phi) / c(th)]])
    w2 = u**2
    T = P.thrust_coeff * w2.sum()
    tau = np.array([P.arm_length * P.thrust_coeff * (w2[3] - w2[1]), P.arm_length * P.thrust_coeff * (w2[2] - w2[0]),
                    P.drag_torque_coeff * (w2[0] - w2[1] + w2[2] - w2[3])])
    I = np.diag([P.Ixx, P.Iyy, P.Izz])
    acc = (np.array([0, 0, -P.mass * P.gravity]) + R @ np.array([0, 0, T]) - np.array(P.drag) * v) / P.mass
    wdot = np.linalg.solve(I, tau - np.cross(w, I @ w))
    return np.concatenate([v, Winv @ w, acc, wdot])


def cartpole_reference(x, u, P):
    """Gymnasium's CartPole accelerations (classic_control/cartpole.py, frictionless)."""
    _, th, _, thd = x
    total = P.mass_cart + P.mass_pole
    temp = (u[0] + P.mass_pole * P.half_length * thd**2 * np.sin(th)) / total
    thacc = (P.gravity * np.sin(th) - np.cos(th) * temp) / (
        P.half_length * (4.0 / 3.0 - P.mass_pole * np.cos(th) ** 2 / total))
    xacc = temp - P.mass_pole * P.half_length * thacc * np.cos(th) / total
    return np.array([x[2], thd, xacc, thacc])


def test_quadcopter_matches_independent_equations():
    for drag in [(0.0, 0.0, 0.0), (0.25, 0.25, 0.25)]:
        model = Quadcopter(drag=drag)
        f = vector_field_function(model)
        rng = np.random.default_rng(1)
        for _ in range(20):
            x = np.concatenate([rng.normal(size=3), rng.uniform(-0.8, 0.8, 3), rng.normal(size=6)])
            u = rng.uniform(600, 650, 4)
            np.testing.assert_allclose(f(x, u), quad_reference(x, u, model.params), rtol=1e-12, atol=1e-12)


def test_quadcopter_hovers_at_hover_speed():
    model = Quadcopter()
    assert model.hover_speed == pytest.approx(620.6, abs=0.05)
    f = vector_field_function(model)
    np.testing.assert_allclose(f(model.x_target, model.u_ref), 0.0, atol=1e-12)
    assert np.all(model.u_lower == 600) and np.all(model.u_upper == 650)
    np.testing.assert_array_equal(model.x_target[:3], [1, 3, 2])


def test_cartpole_matches_gymnasium_equations():
    model = CartPole()
    f = vector_field_function(model)
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, u = rng.normal(size=4), rng.uniform(-10, 10, 1)
        np.testing.assert_allclose(f(x, u), cartpole_reference(x, u, model.params), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.x_start, [0, np.pi, 0, 0])


def test_car_vector_field_and_defaults():
    model = Car()
    f = vector_field_function(model)
    x, u = np.array([0.3, -1.0, 0.7, 1.5]), np.array([0.4, -1.2])
    np.testing.assert_allclose(f(x, u), [1.5 * np.sin(0.7), 1.5 * np.cos(0.7), 0.4 * 1.5, -1.2])
    np.testing.assert_allclose(model.x_target, [2, 3, np.pi / 2, 0])
    np.testing.assert_allclose(model.u_upper, [np.pi / 2, 2])
    np.testing.assert_allclose(model.u_lower, [-np.pi / 2, -2])


def test_parameters_are_frozen_and_overridable():
    model = Quadcopter(mass=0.5)
    assert model.params.mass == 0.5
    assert model.hover_speed == pytest.approx(np.sqrt(0.5 * 9.81 / (4 * 2.98e-6)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.params.mass = 1.0
    with pytest.raises(TypeError, match="unknown parameter"):
        Quadcopter(masss=0.5)
    assert model.cache_key() != Quadcopter().cache_key()
    assert Quadcopter().cache_key() == Quadcopter().cache_key()


def test_models_pickle_and_registry():
    for name in ("car", "quadcopter", "cartpole"):
        model = make_model(name)
        clone = pickle.loads(pickle.dumps(model))
        assert clone == model and clone.cache_key() == model.cache_key()
    with pytest.raises(ValueError, match="unknown model 'boat'"):
        make_model("boat")
