"""Gymnasium environments with the step duration τ in the action."""
from bo_ddp_gym.envs.systems import (CarEnv, CarObstaclesEnv, CartPoleEnv, QuadcopterEnv, QuadcopterObstaclesEnv,
                                     TaskEnv, build_task)
from bo_ddp_gym.envs.timed_env import TimedControlEnv

ENV_IDS = {"BODDP-Car-v0": "bo_ddp_gym.envs:CarEnv", "BODDP-Quadcopter-v0": "bo_ddp_gym.envs:QuadcopterEnv",
           "BODDP-CartPole-v0": "bo_ddp_gym.envs:CartPoleEnv", "BODDP-Task-v0": "bo_ddp_gym.envs:TaskEnv",
           "BODDP-CarObstacles-v0": "bo_ddp_gym.envs:CarObstaclesEnv",
           "BODDP-QuadcopterObstacles-v0": "bo_ddp_gym.envs:QuadcopterObstaclesEnv"}
# gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point") (also the default when no mode is given)
VECTOR_ENV_IDS = {"BODDP-Car-v0": "bo_ddp_gym.envs.vector_env:CarVectorEnv",
                  "BODDP-Quadcopter-v0": "bo_ddp_gym.envs.vector_env:QuadcopterVectorEnv",
                  "BODDP-CartPole-v0": "bo_ddp_gym.envs.vector_env:CartPoleVectorEnv",
                  "BODDP-Task-v0": "bo_ddp_gym.envs.vector_env:TaskVectorEnv",
                  "BODDP-CarObstacles-v0": "bo_ddp_gym.envs.vector_env:CarObstaclesVectorEnv",
                  "BODDP-QuadcopterObstacles-v0": "bo_ddp_gym.envs.vector_env:QuadcopterObstaclesVectorEnv"}

__all__ = ["TimedControlEnv", "CarEnv", "QuadcopterEnv", "CartPoleEnv", "TaskEnv", "CarObstaclesEnv",
           "QuadcopterObstaclesEnv", "build_task", "ENV_IDS", "VECTOR_ENV_IDS"]
