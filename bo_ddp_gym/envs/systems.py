"""The registered environments: the paper's car and quadcopter, and the Fig. 2 cart-pole."""
from __future__ import annotations

from typing import Callable

from bo_ddp_gym.envs.timed_env import TimedControlEnv
from bo_ddp_gym.models import DynamicsModel
from bo_ddp_gym.tasks import (CAR_OBSTACLES, QUADCOPTER_OBSTACLES, Task, _weights, car_task, cartpole_task,
                              quadcopter_task)


def build_task(factory: Callable[..., Task], default_ratio: float, *, w_e=None, w_t=None, w_f=None,
               w_t_over_w_e=None, horizon=None, start=None, target=None, tau_max=None, tau_min=None,
               model: DynamicsModel | None = None, obstacles=None) -> Task:
    """The paper's task from `factory`, with the keywords that were given overriding its defaults (τ₀ and
    the trust region follow τ_max)."""
    if w_t_over_w_e is not None and (w_e is not None or w_t is not None):
        raise ValueError("give either w_t_over_w_e or (w_e, w_t), not both")
    changes = {k: v for k, v in dict(w_e=w_e, w_t=w_t, w_f=w_f, horizon=horizon, x_start=start, x_target=target,
                                     tau_max=tau_max, tau_min=tau_min, model=model,
                                     obstacles=None if obstacles is None else tuple(obstacles)).items() if v is not None}
    weights = ({"w_e": changes.pop("w_e", 1.0 if w_t is not None else None), "w_t": changes.pop("w_t", None)}
               if (w_e is not None or w_t is not None) else {})
    ratio = None if weights else (default_ratio if w_t_over_w_e is None else w_t_over_w_e)
    if weights:  # a single weight keeps the other at the default ratio's value
        w_e0, w_t0 = _weights(default_ratio)
        weights = {"w_e": w_e0 if w_e is None else w_e, "w_t": w_t0 if w_t is None else w_t}
    return factory(ratio, **changes, **weights)


class _SystemEnv(TimedControlEnv):
    task_factory: Callable[..., Task]
    default_ratio: float
    default_obstacles: tuple | None = None

    def __init__(self, *, w_e=None, w_t=None, w_f=None, w_t_over_w_e=None, horizon=None, start=None, target=None,
                 tau_max=None, tau_min=None, model=None, order: int = 4, integrator: str = "taylor", noise=0.0,
                 reward_shaping=None, randomize_start: bool = False, render_mode=None, obstacles=None,
                 randomize_obstacles: bool = False, plant: dict | None = None) -> None:
        task = build_task(type(self).task_factory, self.default_ratio, w_e=w_e, w_t=w_t, w_f=w_f,
                          w_t_over_w_e=w_t_over_w_e, horizon=horizon, start=start, target=target,
                          tau_max=tau_max, tau_min=tau_min, model=model,
                          obstacles=self.default_obstacles if obstacles is None else obstacles)
        super().__init__(task, order=order, integrator=integrator, noise=noise, reward_shaping=reward_shaping,
                         randomize_start=randomize_start, render_mode=render_mode,
                         randomize_obstacles=randomize_obstacles, plant=plant)


class CarEnv(_SystemEnv):
    """BODDP-Car-v0: the paper's car (Sec. V-A), default w_t/w_e = 1, w_f = 5000, N = 100, τ ≤ 0.1 s.

    randomize_start draws x, y ∈ ±0.5 m and φ ∈ ±π/4 around the origin, at rest.
    """

    task_factory = staticmethod(car_task)
    default_ratio = 1.0


class QuadcopterEnv(_SystemEnv):
    """BODDP-Quadcopter-v0: the paper's quadcopter (Sec. V-B), default w_t/w_e = 199, energy (u − u_hov)²·τ.

    randomize_start draws the position in ±0.5 m around the origin, at rest and level.
    """

    task_factory = staticmethod(quadcopter_task)
    default_ratio = 199.0


class CarObstaclesEnv(CarEnv):
    """BODDP-CarObstacles-v0: BODDP-Car-v0 with two circles on its unconstrained optimal path
    (bo_ddp_gym.tasks.CAR_OBSTACLES; `obstacles=` replaces them). A step state inside one ends the episode
    (TimedControlEnv: info["collision"], COLLISION_PENALTY)."""

    default_obstacles = CAR_OBSTACLES


class QuadcopterObstaclesEnv(QuadcopterEnv):
    """BODDP-QuadcopterObstacles-v0: BODDP-Quadcopter-v0 with a sphere on its unconstrained optimal path
    (bo_ddp_gym.tasks.QUADCOPTER_OBSTACLES; `obstacles=` replaces it)."""

    default_obstacles = QUADCOPTER_OBSTACLES


class CartPoleEnv(_SystemEnv):
    """BODDP-CartPole-v0: swing the Fig. 2 cart-pole up from hanging, default w_t/w_e = 1, w_f = 1000.

    randomize_start draws x ∈ ±0.5 m and θ ∈ π ± 0.3 rad, at rest.
    """

    task_factory = staticmethod(cartpole_task)
    default_ratio = 1.0


def resolve_task(task: Task | None, model, fields: dict) -> Task:
    """The task of BODDP-Task-v0: `task` as given, or make_task(model, **fields); the model may be an
    instance or a 'module:Class' string; `start`/`target` are accepted for x_start/x_target."""
    from bo_ddp_gym.models import make_model
    from bo_ddp_gym.tasks import make_task

    if task is not None:
        if model is not None or fields:
            raise ValueError(f"give either task= or model= with task fields, not both (got task and "
                             f"{['model'] * (model is not None) + sorted(fields)})")
        if not isinstance(task, Task):
            raise TypeError(f"task must be a bo_ddp_gym.Task, got {type(task).__name__}")
        return task
    if model is None:
        raise ValueError("BODDP-Task-v0 needs task=Task(...) (see bo_ddp_gym.make_task) or model=...")
    if isinstance(model, str):
        model = make_model(model)
    fields = dict(fields)
    for alias, name in (("start", "x_start"), ("target", "x_target")):
        if alias in fields:
            fields[name] = fields.pop(alias)
    return make_task(model, **fields)


class TaskEnv(TimedControlEnv):
    """BODDP-Task-v0: any task, e.g. gym.make("BODDP-Task-v0", task=make_task(MyModel())), or
    gym.make("BODDP-Task-v0", model=MyModel(), w_t_over_w_e=3.0) with make_task's keywords."""

    def __init__(self, task: Task | None = None, *, model=None, order: int = 4, integrator: str = "taylor",
                 noise=0.0, reward_shaping=None, randomize_start: bool = False, render_mode=None,
                 randomize_obstacles: bool = False, plant: dict | None = None, **task_fields) -> None:
        super().__init__(resolve_task(task, model, task_fields), order=order, integrator=integrator, noise=noise,
                         reward_shaping=reward_shaping, randomize_start=randomize_start, render_mode=render_mode,
                         randomize_obstacles=randomize_obstacles, plant=plant)
