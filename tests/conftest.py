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
