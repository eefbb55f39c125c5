# TQC hyperparameters (sb3-contrib's Truncated Quantile Critics), RL Zoo layout: one entry per env id.
# n_envs is per train scenario (6 scenarios). The cost is scaled by 100 (reward_weights, train-only:
# the leaderboard scores with the env's default weights) and the return is not normalised: with
# VecNormalize's norm_reward the return's running std, set by the 5 m failures of early exploration,
# shrinks the per-step reward of a holding vehicle to ~1e-4 (docs/training.md, "Why plain SAC failed").
UBVMS-Station-v0: &plain
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs:
    action_mode: wrench
    reward_weights: {pos: 100.0, psi: 50.0, effort: 1.0, rate: 10.0}
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [128, 128], n_critics: 2, n_quantiles: 25}

UBVMS-StationResidual-v0: &residual
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs:
    action_mode: wrench
    expert: dobc_mpc
    residual_scale: 0.3
    reward_weights: {pos: 100.0, psi: 50.0, effort: 1.0, rate: 10.0}
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  target_entropy: -6.0
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [128, 128], n_critics: 2, n_quantiles: 25}

UBVMS-Track-v0: *plain
UBVMS-TrackResidual-v0: *residual
UBVMS-Intervention-v0: *plain
UBVMS-InterventionResidual-v0: *residual
