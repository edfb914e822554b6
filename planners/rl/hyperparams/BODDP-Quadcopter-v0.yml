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
  # Tuned 2026-12-18 (experiments/tune.py, results/tuning/ppo-quadcopter-199: Optuna TPE + median pruning, 40
  # trials x 300k env steps, training seed 0, w_t/w_e = 199; objective: mean J over the paper's start and 10
  # random tuning starts, seeds 30000+, disjoint from the comparison's; 5 completed, 35 pruned, 1 lost to a
  # killed process). Best: trial 3, mean J 1.55e5 — ~90x the planner's J* = 1680 at that budget: PPO does
  # not reach the target in 300k steps with any setting tried. Like the car's search,
  # it chose no shaping; the untuned entry before (shaping on, 4 x 512, 64x64, lr 3e-4) is close to
  # trial 0 (J 3.6e7). Checked at 5M steps (results/rl_long/quadcopter-199/ppo-tuned-const-lr, seed 0): the
  # search's constant rate 4.5e-4 drifts upward after 1M steps (J 7.0e4 at 1M, 2.1e5 at 3.5M), as the car's
  # tuned rate did; so, as for the car, the comparison decays it linearly to 0 over its 5M steps
  # (lin_4.5e-4); the rest is the search's best.
  env_kwargs: {reward_shaping: null}
  n_envs: 8
  policy: MlpPolicy
  n_steps: 2048
  batch_size: 256
  gae_lambda: 0.95
  gamma: 1.0
  n_epochs: 10
  ent_coef: 0.005205878993977009
  learning_rate: lin_4.5e-4   # the search's best at 300k steps: 0.00045004551479319233, constant (see above)
  clip_range: 0.2
  normalize: {clip_reward: 10.0}
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [128, 128]}}
sac: &sac
  # Searched 2026-12-21 (experiments/tune.py --algo sbx-sac, results/tuning/sbx-sac-quadcopter-199: Optuna TPE +
  # median pruning, 12 different settings x 50k env steps at one gradient step per env step, training seed 0,
  # w_t/w_e = 199; 18 trials, of which 4 repeated earlier settings after a restart (the sampler's seeding,
  # fixed since) and 2 were interrupted). Best: trial 17 (no shaping, reward clip 10, 64x64, warm-up 1000,
  # tau 0.005, entropy weight from 1), mean J 7.33e5 over the tuning starts (7.45e5 from the paper's start;
  # BO-DDP 1679.8). The Pendulum-derived entry before (lr 1e-3, batch 256, 256x256, potential shaping) has no
  # run to compare with. Searched with sbx's SAC; SB3's SAC, sbx's SAC/TQC and the BC-seeded SAC share it.
  env_kwargs: {reward_shaping: null}
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 8.416237535859788e-05
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 128
  tau: 0.005
  ent_coef: auto
  normalize: {clip_reward: 10.0}
  policy_kwargs: {net_arch: [64, 64]}
td3: &td3
  # Searched 2026-12-21 (experiments/tune.py --algo sbx-td3, results/tuning/sbx-td3-quadcopter-199: Optuna TPE +
  # median pruning, 12 trials x 50k env steps at one gradient step per env step, training seed 0, w_t/w_e =
  # 199; 8 completed, 4 pruned). Best: trial 1 (no shaping, no reward clip, 128x128, warm-up 100, tau 0.02,
  # action noise 0.2), mean J 8.84e4 over the tuning starts (8.76e4 from the paper's start; BO-DDP 1679.8).
  # The Pendulum-derived entry before (lr 1e-3, batch 256, 256x256, warm-up 1000, tau 0.005, noise 0.1,
  # shaping on, reward clip 10) has no run to compare with. Searched with sbx's TD3; SB3's TD3 shares it.
  env_kwargs: {reward_shaping: null}
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 0.002188061139858237
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 100
  batch_size: 128
  tau: 0.02
  action_noise_std: 0.2
  normalize: {clip_reward: 1.0e+9}
  policy_kwargs: {net_arch: [128, 128]}
# The same settings for the JAX implementations (sbx, planners.rl.setup.JAX_ALGOS; TQC as SAC with sbx's
# default quantiles): not tuned on their own
sbx-sac: *sac
sbx-tqc: *sac
sbx-td3: *td3
env:
  reward_shaping: potential
  randomize_start: true
