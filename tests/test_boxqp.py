"""The projected-Newton box QP against brute-force enumeration of active sets."""
import itertools

import numpy as np
import pytest

from planners.boxqp import HESSIAN_NOT_PD, box_qp


def brute_force(H, g, lo, hi):
    """Global minimum of a convex box QP: try every (free / at lower / at upper) assignment."""
    n = g.size
    best, best_x = np.inf, None
    for assign in itertools.product((0, 1, 2), repeat=n):
        x = np.zeros(n)
        fixed = np.array([a != 0 for a in assign])
        x[fixed] = [lo[i] if a == 1 else hi[i] for i, a in enumerate(assign) if a != 0]
        free = ~fixed
        if free.any():
            Hf = H[np.ix_(free, free)]
            rhs = -(g[free] + H[np.ix_(free, fixed)] @ x[fixed])
            try:
                x[free] = np.linalg.solve(Hf, rhs)
            except np.linalg.LinAlgError:
                continue
        if np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12):
            v = g @ x + 0.5 * x @ H @ x
            if v < best - 1e-14:
                best, best_x = v, x
    return best_x, best


def random_qp(rng, n, kind):
    A = rng.normal(size=(n, n))
    if kind == "pd":
        H = A @ A.T + 0.1 * np.eye(n)
    elif kind == "indefinite":
        H = A + A.T
    else:  # degenerate: positive semidefinite of rank n-1
        v = rng.normal(size=(n, n - 1))
        H = v @ v.T
    g = rng.normal(size=n) * 3
    lo = -rng.uniform(0.1, 2.0, n)
    hi = rng.uniform(0.1, 2.0, n)
    return H, g, lo, hi


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_matches_brute_force_on_convex_qps(n):
    rng = np.random.default_rng(n)
    for _ in range(40):
        H, g, lo, hi = random_qp(rng, n, "pd")
        res = box_qp(H, g, lo, hi, x0=rng.uniform(lo, hi))
        x_bf, v_bf = brute_force(H, g, lo, hi)
        assert res.status > 0
        v = g @ res.x + 0.5 * res.x @ H @ res.x
        assert v == pytest.approx(v_bf, rel=1e-9, abs=1e-10)
        np.testing.assert_allclose(res.x, x_bf, atol=1e-6)
        assert np.all(res.x >= lo) and np.all(res.x <= hi)
        # the free set and the Cholesky factor describe the solution
        if res.chol is not None:
            Hf = H[np.ix_(res.free, res.free)]
            np.testing.assert_allclose(res.chol @ res.chol.T, Hf, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("kind", ["indefinite", "degenerate"])
def test_nonconvex_qps_report_failure_or_solve(kind):
    """A free block that is not positive definite is reported (the DDP then raises μ); once regularized
    the QP matches brute force."""
    rng = np.random.default_rng(7)
    failures = 0
    for _ in range(40):
        H, g, lo, hi = random_qp(rng, 3, kind)
        res = box_qp(H, g, lo, hi)
        assert np.all(res.x >= lo) and np.all(res.x <= hi)
        if res.status == HESSIAN_NOT_PD:
            failures += 1
            with pytest.raises(np.linalg.LinAlgError):
                np.linalg.cholesky(H[np.ix_(res.free, res.free)])
        else:
            Hf = H[np.ix_(res.free, res.free)] if res.free.any() else np.eye(1)
            assert np.all(np.linalg.eigvalsh(Hf) > 0)  # it only ever stopped on a PD free block
        mu = max(0.0, -np.linalg.eigvalsh(H).min()) + 1.0
        Hr = H + mu * np.eye(3)
        reg = box_qp(Hr, g, lo, hi)
        _, v_bf = brute_force(Hr, g, lo, hi)
        assert g @ reg.x + 0.5 * reg.x @ Hr @ reg.x == pytest.approx(v_bf, rel=1e-9, abs=1e-10)
    assert failures > 0


def test_all_clamped_and_infeasible_bounds():
    H, g = np.eye(2), np.array([5.0, -5.0])
    res = box_qp(H, g, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    np.testing.assert_array_equal(res.x, [-1.0, 1.0])
    assert not res.free.any()
    with pytest.raises(ValueError, match="infeasible bounds"):
        box_qp(H, g, np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    # a zero-width box (τ fixed in the warm start) is fine
    res = box_qp(H, g, np.array([0.3, -1.0]), np.array([0.3, 1.0]))
    assert res.x[0] == 0.3 and res.x[1] == 1.0
