"""bo-ddp-gym: Gymnasium environments whose action includes the step duration τ, and their models.

Importing the package registers BODDP-Car-v0, BODDP-Quadcopter-v0, BODDP-CartPole-v0, BODDP-Task-v0
(any task: gym.make("BODDP-Task-v0", task=make_task(MyModel()))) and the obstacle variants
BODDP-CarObstacles-v0 and BODDP-QuadcopterObstacles-v0 with Gymnasium
(Gymnasium 1.x no longer reads plugin entry points), so `gym.make("bo_ddp_gym:BODDP-Car-v0")` works too.
"""
import gymnasium as _gym

from bo_ddp_gym.envs import ENV_IDS as _ENV_IDS
from bo_ddp_gym.envs import VECTOR_ENV_IDS as _VECTOR_ENV_IDS
from bo_ddp_gym.integrators import ExactFlow, RK4Flow, TaylorFlow
from bo_ddp_gym.models import Car, CartPole, DynamicsModel, Quadcopter, make_model
from bo_ddp_gym.tasks import Task, car_task, cartpole_task, make_task, quadcopter_task

for _id, _entry in _ENV_IDS.items():
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=_entry, vector_entry_point=_VECTOR_ENV_IDS[_id], disable_env_checker=False)

__version__ = "0.1.0"
__all__ = ["TaylorFlow", "RK4Flow", "ExactFlow", "DynamicsModel", "Car", "CartPole", "Quadcopter", "make_model",
           "Task", "make_task", "car_task", "quadcopter_task", "cartpole_task"]
