import numpy as np
import pytest

from bo_ddp_gym import TaylorFlow
from bo_ddp_gym.models import Car, CartPole, Quadcopter

MODEL_CLASSES = {"car": Car, "cartpole": CartPole, "quadcopter": Quadcopter}


@pytest.fixture(scope="session")
def flow_cache():
    cache = {}

    def get(name: str, order: int = 4, backend: str = "auto") -> TaylorFlow:
        key = (name, order, backend)
        if key not in cache:
            cache[key] = TaylorFlow(MODEL_CLASSES[name](), order=order, backend=backend)
        return cache[key]

    return get


def random_point(model, rng):
    """A random state and an in-bounds control (quadcopter near hover, small angles)."""
    if model.name == "quadcopter":
        x = np.concatenate([rng.normal(size=3), rng.uniform(-0.3, 0.3, 3), rng.normal(size=3), rng.uniform(-0.5, 0.5, 3)])
    else:
        x = rng.normal(size=model.n)
    u = rng.uniform(model.u_lower, model.u_upper)
    return x, u


@pytest.fixture
def trapped_car_case():
    """(env, previous plan, x, k, target, paid) of tests/data/car_inf_trapped_label.npz: a state of a noisy expert
    rollout on the car at w_t/w_e = ∞ whose label, warm-started from the saved previous plan, is trapped."""
    from pathlib import Path
    from types import SimpleNamespace

    import gymnasium as gym

    import bo_ddp_gym  # noqa: F401

    case = np.load(Path(__file__).parent / "data" / "car_inf_trapped_label.npz")
    env = gym.make("BODDP-Car-v0", w_t_over_w_e=float("inf")).unwrapped
    previous = SimpleNamespace(X=case["X"], U=case["U"], T=case["T"], K=case["K"], problem=None,
                               cost=float(case["cost"]), terminal_error=float(case["terminal_error"]))
    return env, previous, case["x"], int(case["k"]), case["target"], float(case["paid"])
