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
  # Tuned 2026-12-17 (experiments/tune.py, results/tuning/ppo-car-1: Optuna TPE + median pruning, 40 trials x
  # 300k env steps, training seed 0, w_t/w_e = 1; objective: mean J over the paper's start and 10 random tuning
  # starts, seeds 30000+, disjoint from the comparison's). Best: trial 10, mean J 13.8 (the median completed
  # trial: 49; search.png). Earlier measurement kept for the record: without the
  # potential shaping J from the paper's start was 28.9 / 29.7 against 58.6 / 57.9 with it (1M steps, seeds 0
  # and 1, results/rl_defaults); the search also chose no shaping. Checked at 5M steps (issue 18.3,
  # results/rl_long): the tuned learning rate lin_2.1e-3, stretched over 5M steps, collapsed after ~300k
  # (J 277 at 500k, 2e5 at 2M); lin_3e-4 improves steadily (J 23.5 at 500k, 10.1 at 3M). The comparison
  # trains 5M steps, so the learning rate here is lin_3e-4; the rest is the 300k-step search's best.
  env_kwargs: {reward_shaping: null}
  n_envs: 4
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.98
  gamma: 1.0
  n_epochs: 20
  ent_coef: 0.00035070240538116184
  learning_rate: lin_3e-4   # the search's best at 300k steps: lin_0.002096728401300885 (see above)
  clip_range: 0.2
  normalize: {clip_reward: 10.0}
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [256, 256]}}
sac: &sac
  # Searched 2026-12-18 (experiments/tune.py --algo sbx-sac, results/tuning/sbx-sac-car-1: Optuna TPE + median
  # pruning, 16 trials x 50k env steps at one gradient step per env step, training seed 0, w_t/w_e = 1; 7
  # completed, 9 pruned). Best: trial 4, mean J 2576 over the tuning starts (2388 from the paper's start;
  # BO-DDP 7.34). The Pendulum-derived entry before (lr 1e-3, batch 256, 256x256, warm-up 1000, entropy weight
  # from 1.0, potential shaping) was at J 7.7e5 and 1.8e5 from the paper's start after 40k and 60k steps of its
  # 200k-step run (results/rl_long/car-1/sbx-sac-untuned). Searched with sbx's SAC (~1.5x SB3's speed per
  # core); SB3's SAC, sbx's SAC/TQC and the BC-seeded SAC share the entry.
  # gamma 1.0 (not searched) checked against discounting 2026-12-24 (results/rl_long/car-1/sbx-sac-gamma0.99
  # and -gamma0.95: this entry with gamma 0.99 or 0.95, seed 0, 200k env steps; VecNormalize's reward scale
  # unchanged, its return discount then fixed at 1.0, which now follows gamma unless normalize sets it): J from
  # the paper's start at the end 2.3e4 and 3.2e4, against 2.0e3 for the sweep's gamma-1 seed 0 and 903-1.9e4
  # over its five seeds at the same 200k steps (before their plateau-rule retrains to 300k).
  # Discounting does not rescue SAC here; gamma stays 1.0.
  env_kwargs: {reward_shaping: null}
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 0.0005192032534497486
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 128
  tau: 0.02
  ent_coef: auto_0.1
  normalize: {clip_reward: 10.0}
  policy_kwargs: {net_arch: [128, 128]}
td3: &td3
  # Searched 2026-12-18 (experiments/tune.py --algo sbx-td3, results/tuning/sbx-td3-car-1: Optuna TPE + median
  # pruning, 12 trials x 50k env steps at one gradient step per env step, training seed 0, w_t/w_e = 1; 7
  # completed, 5 pruned). Best: trial 1 (potential shaping, no reward clip, 64x64, warm-up 100, tau 0.02),
  # mean J 3304 over the tuning starts (2115 from the paper's start; BO-DDP 7.34); no TD3 run of the
  # Pendulum-derived entry before (lr 1e-3, 256x256, warm-up 1000, tau 0.005, reward clip 10) exists to
  # compare with. Searched with sbx's TD3; SB3's TD3 shares the entry.
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 0.0008579567837713562
  gamma: 1.0
  buffer_size: 200000
  learning_starts: 100
  batch_size: 256
  tau: 0.02
  action_noise_std: 0.1
  normalize: {clip_reward: 1.0e+9}
  policy_kwargs: {net_arch: [64, 64]}
# The same settings for the JAX implementations (sbx, planners.rl.setup.JAX_ALGOS; TQC as SAC with sbx's
# default quantiles): not tuned on their own
sbx-sac: *sac
sbx-tqc: *sac
sbx-td3: *td3
env:
  reward_shaping: potential
  randomize_start: true
