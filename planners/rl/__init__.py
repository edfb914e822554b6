"""Stable-baselines3 baselines on the same reward as BO-DDP: training, behaviour cloning, evaluation."""
