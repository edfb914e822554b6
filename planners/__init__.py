"""Planners over the bo_ddp_gym models: the BO-DDP solver, policies built on it, RL baselines."""
