"""Dynamics models: one object per system, its symbolic vector field, bounds and paper defaults."""
from bo_ddp_gym.models.base import DynamicsModel
from bo_ddp_gym.models.car import Car, CarParams
from bo_ddp_gym.models.cartpole import CartPole, CartPoleParams
from bo_ddp_gym.models.quadcopter import Quadcopter, QuadcopterParams

MODELS: dict[str, type[DynamicsModel]] = {"car": Car, "quadcopter": Quadcopter, "cartpole": CartPole}


def model_class(spec: str) -> type[DynamicsModel]:
    """A model class from a built-in name ('car', 'quadcopter', 'cartpole'), 'package.module:Class' or
    'path/to/file.py:Class' (a model defined outside the package)."""
    if spec in MODELS:
        return MODELS[spec]
    module_name, sep, cls_name = spec.rpartition(":")
    if not sep or not module_name or not cls_name:
        raise ValueError(f"unknown model {spec!r}; give one of {sorted(MODELS)} or MODULE:CLASS (e.g. mypkg.boat:Boat "
                         "or path/to/boat.py:Boat)")
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.is_file():
            raise ValueError(f"model {spec!r}: no such file {path}")
        mod_spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(mod_spec)
        # registered before it runs, as `import` does: dataclasses (with `from __future__ import annotations`)
        # and pickle look the module up by name
        previous = sys.modules.get(path.stem)
        sys.modules[path.stem] = module
        try:
            mod_spec.loader.exec_module(module)
        except BaseException:
            if previous is None:
                sys.modules.pop(path.stem, None)
            else:
                sys.modules[path.stem] = previous
            raise
    else:
        try:
            module = importlib.import_module(module_name)
        except ImportError as err:
            raise ValueError(f"model {spec!r}: cannot import {module_name} ({err})") from None
    cls = getattr(module, cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, DynamicsModel)):
        raise ValueError(f"model {spec!r}: {module_name} has no DynamicsModel subclass named {cls_name}")
    return cls


def make_model(name: str, **params) -> DynamicsModel:
    """An instance of `model_class(name)` with parameter overrides."""
    return model_class(name)(**params)


__all__ = ["DynamicsModel", "Car", "CarParams", "CartPole", "CartPoleParams", "Quadcopter",
           "QuadcopterParams", "MODELS", "make_model", "model_class"]
