"""The Taylor flow of Sec. IV: derivatives vs finite differences, accuracy vs a tight ODE solve."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bo_ddp_gym import RK4Flow
from bo_ddp_gym.integrators.build import vector_field_function

from conftest import MODEL_CLASSES, random_point

MODELS = ["car", "cartpole", "quadcopter"]


def polynomial(flow, z):
    """The truncated Taylor polynomial at z = [x, u, τ] (τ may be negative here: it is a polynomial)."""
    n, m = flow.n, flow.m
    return flow._step_checked(z[None, :n], z[None, n:n + m], z[None, n + m])[0]


def fd_jacobian_hessian(flow, z):
    nz = z.size
    h = 1e-4 * np.maximum(1.0, np.abs(z))
    J = np.zeros((flow.n, nz))
    H = np.zeros((flow.n, nz, nz))
    E = np.diag(h)
    for a in range(nz):
        J[:, a] = (polynomial(flow, z + E[a]) - polynomial(flow, z - E[a])) / (2 * h[a])
        for b in range(a, nz):
            d = (polynomial(flow, z + E[a] + E[b]) - polynomial(flow, z + E[a] - E[b])
                 - polynomial(flow, z - E[a] + E[b]) + polynomial(flow, z - E[a] - E[b])) / (4 * h[a] * h[b])
            H[:, a, b] = H[:, b, a] = d
    return J, H


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("tau", [0.0, 0.05, 0.1])
def test_derivatives_match_finite_differences(flow_cache, name, tau):
    flow = flow_cache(name)
    rng = np.random.default_rng(10)
    for _ in range(3):
        x, u = random_point(flow.model, rng)
        F, Fz, Fzz = flow.derivatives(x, u, tau)
        z = np.concatenate([x, u, [tau]])
        J, H = fd_jacobian_hessian(flow, z)
        np.testing.assert_allclose(F, flow.step(x, u, tau), rtol=1e-14, atol=1e-14)
        assert np.linalg.norm(Fz - J) / np.linalg.norm(Fz) < 1e-6
        # every block on its own scale: the quadcopter's F_uu is ~1e-6 of ‖F_zz‖, so a whole-tensor norm
        # would let a 50 % error in it pass; FD noise is ~1e-8·‖F_zz‖ per entry, hence the absolute floor
        n, m = flow.n, flow.m
        xs, us, ts = slice(0, n), slice(n, n + m), slice(n + m, n + m + 1)
        floor = 1e-7 * np.linalg.norm(Fzz)
        for name_, (a, b) in {"F_xx": (xs, xs), "F_xu": (xs, us), "F_uu": (us, us), "F_xτ": (xs, ts),
                              "F_uτ": (us, ts), "F_ττ": (ts, ts)}.items():
            block, fd = Fzz[:, a, b], H[:, a, b]
            err = np.linalg.norm(block - fd)
            assert err <= 1e-5 * np.linalg.norm(block) + floor * block.size / Fzz.size, (name_, err, np.linalg.norm(block))
        assert np.all(np.isfinite(Fzz))
        np.testing.assert_array_equal(Fzz, np.swapaxes(Fzz, 1, 2))


@pytest.mark.parametrize("name", MODELS)
def test_tau_zero_is_identity_with_vector_field_derivative(flow_cache, name):
    flow = flow_cache(name)
    model = flow.model
    x, u = random_point(model, np.random.default_rng(3))
    F, Fz, _ = flow.derivatives(x, u, 0.0)
    np.testing.assert_array_equal(F, x)
    np.testing.assert_array_equal(Fz[:, : model.n], np.eye(model.n))
    np.testing.assert_allclose(Fz[:, -1], vector_field_function(model)(x, u), rtol=1e-13, atol=1e-13)


def exact_step(model, x, u, tau):
    f = vector_field_function(model)
    sol = solve_ivp(lambda t, s: f(s, u), (0, tau), x, method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:, -1]


@pytest.mark.parametrize("name", ["car", "quadcopter", "cartpole"])
@pytest.mark.parametrize("order", [2, 3, 4])
def test_one_step_error_has_order_p_plus_one(flow_cache, name, order):
    flow = flow_cache(name, order)
    model = flow.model
    rng = np.random.default_rng(4)
    x, u = random_point(model, rng)
    if name == "car":
        x[3] = 1.5  # moving, so that all states couple
    taus = [0.04, 0.02, 0.01]
    errors = [np.linalg.norm(flow.step(x, u, t) - exact_step(model, x, u, t)) for t in taus]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    expected = 2.0 ** (order + 1)
    for r in ratios:
        assert 0.6 * expected < r < 1.5 * expected, (errors, ratios)


def test_taylor_matches_tight_ode_solve_to_truncation_error(flow_cache):
    """Over a whole trajectory of 50 ms steps the order-4 flow stays close to the true solution."""
    flow = flow_cache("car", 4)
    model = flow.model
    rng = np.random.default_rng(5)
    U = rng.uniform(model.u_lower, model.u_upper, (40, 2))
    T = np.full(40, 0.05)
    X = flow.rollout(model.x_start, U, T)
    x = model.x_start
    for k in range(40):
        x = exact_step(model, x, U[k], T[k])
        # local error is O(τ^5) ≈ 3e-7·C per step; accumulated over 40 steps stays below 1e-4
        assert np.linalg.norm(X[k + 1] - x) < 1e-4


def test_rk4_reference_has_fourth_order(flow_cache):
    model = MODEL_CLASSES["quadcopter"]()
    rk4 = RK4Flow(model)
    x, u = random_point(model, np.random.default_rng(6))
    e = [np.linalg.norm(rk4.step(x, u, t) - exact_step(model, x, u, t)) for t in (0.04, 0.02)]
    assert 0.6 * 32 < e[0] / e[1] < 1.5 * 32
    X = rk4.rollout(x, np.tile(u, (3, 1)), np.full(3, 0.02))
    np.testing.assert_allclose(X[1], rk4.step(x, u, 0.02))
