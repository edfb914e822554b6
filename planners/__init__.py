"""Planners over the bo_ddp_gym models: the BO-DDP solver, the policy built on it, reference NLP."""
from planners.policy import BODDPPolicy
from planners.problem import Problem, car_problem, cartpole_problem, quadcopter_problem
from planners.rollouts import Trajectory, collect_demonstrations, rollout
from planners.solver import SolveResult, SolverOptions, solve
from planners.warmcheck import WarmCheck

__all__ = ["BODDPPolicy", "Problem", "car_problem", "quadcopter_problem", "cartpole_problem", "solve",
           "SolverOptions", "SolveResult", "rollout", "collect_demonstrations", "Trajectory",
           "WarmCheck"]
