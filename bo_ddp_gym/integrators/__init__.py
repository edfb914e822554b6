"""Integrators: the Taylor-series flow with derivatives (the planner's map) and reference flows."""
from bo_ddp_gym.integrators.reference import ExactFlow, RK4Flow
from bo_ddp_gym.integrators.taylor import TaylorFlow

__all__ = ["TaylorFlow", "RK4Flow", "ExactFlow"]
