"""bo-ddp-gym: Gymnasium environments whose action includes the step duration τ, and their models."""
from bo_ddp_gym.integrators import ExactFlow, RK4Flow, TaylorFlow
from bo_ddp_gym.models import Car, CartPole, Quadcopter, make_model

__version__ = "0.1.0"
__all__ = ["TaylorFlow", "RK4Flow", "ExactFlow", "Car", "CartPole", "Quadcopter", "make_model"]
