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
sac: &sac
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  policy_kwargs: {net_arch: [256, 256]}
td3: &td3
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 1.0e-3
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  action_noise_std: 0.1
  policy_kwargs: {net_arch: [256, 256]}
# The same settings for the JAX implementations (sbx, planners.rl.setup.JAX_ALGOS; TQC as SAC with sbx's
# default quantiles): not tuned on their own
sbx-sac: *sac
sbx-tqc: *sac
sbx-td3: *td3
env:
  reward_shaping: potential
  randomize_start: true
