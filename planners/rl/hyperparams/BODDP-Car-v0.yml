# rl-zoo3 style hyperparameters (one file per env id, one entry per algorithm).
# Start: rl-zoo3's Pendulum-v1 entries. Changes and why:
# - gamma 1.0 everywhere: the task is finite-horizon with the steps left in the observation, and the
#   return to maximize is exactly −J (undiscounted). With γ < 1 every step is discounted the same
#   whatever its duration τ, so costs paid later (the terminal penalty above all) are discounted
#   more than they should be, which biases an agent towards spending fewer, longer steps.
# - reward_shaping: potential (γ = 1 potential-based shaping, return −J + const): a dense signal.
# - normalize: VecNormalize on observations and rewards (rewards span 1e-3 … 1e4 here).
# - randomize_start: train on the randomized start distribution, evaluate on disjoint seeds.
ppo:
  # Measured 2026-12-16 (experiments/rl_defaults.py, results/rl_defaults: 1M env steps, training seeds 0 and
  # 1, w_t/w_e = 1): without the potential shaping J from the paper's start is 28.9 / 29.7 against 58.6 /
  # 57.9 with it (success over 50 random starts 90 / 88 % against 64 / 58 %), so PPO trains unshaped. With
  # shaping, VecNormalize divides by a return std ~9x larger and the last-metre signal drowns. 8 envs x 1024
  # steps, batch 512, lr 3e-4 -> 0 and a 256x256 value net were not reliably better at this budget (24.4 and
  # 131 on the two seeds; 24.0 and 49.3 without reward clipping): kept as measured, not adopted.
  env_kwargs: {reward_shaping: null}
  n_envs: 4
  policy: MlpPolicy
  n_steps: 512
  batch_size: 256
  gae_lambda: 0.95
  gamma: 1.0
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 3.0e-4
  clip_range: 0.2
  policy_kwargs: {net_arch: [64, 64]}
sac:
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  policy_kwargs: {net_arch: [256, 256]}
td3:
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  action_noise_std: 0.1
  policy_kwargs: {net_arch: [256, 256]}
env:
  reward_shaping: potential
  randomize_start: true
