"""Dynamics models: one object per system, its symbolic vector field, bounds and paper defaults."""
from bo_ddp_gym.models.base import DynamicsModel
from bo_ddp_gym.models.car import Car, CarParams
from bo_ddp_gym.models.cartpole import CartPole, CartPoleParams
from bo_ddp_gym.models.quadcopter import Quadcopter, QuadcopterParams

MODELS: dict[str, type[DynamicsModel]] = {"car": Car, "quadcopter": Quadcopter, "cartpole": CartPole}


def make_model(name: str, **params) -> DynamicsModel:
    """The model registered under `name` ('car', 'quadcopter', 'cartpole')."""
    try:
        cls = MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known: {sorted(MODELS)}") from None
    return cls(**params)


__all__ = ["DynamicsModel", "Car", "CarParams", "CartPole", "CartPoleParams", "Quadcopter",
           "QuadcopterParams", "MODELS", "make_model"]
