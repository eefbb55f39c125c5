# SAC hyperparameters, RL Zoo layout: one entry per env id. n_envs is per train scenario (6 scenarios).
UBVMS-Station-v0: &plain
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {action_mode: wrench}
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  policy_kwargs: {net_arch: [128, 128]}

UBVMS-StationResidual-v0: &residual
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {action_mode: wrench, expert: dobc_antsmc, residual_scale: 0.3}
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
  policy_kwargs: {net_arch: [128, 128]}

# The track and intervention tasks' ids, with the station's settings (so RL Zoo, which reads this
# file by env id, trains every id that trains; the shipped track and intervention agents were
# trained with their own files, ppo_track.yml and ppo_intervention.yml).
UBVMS-Track-v0: *plain
UBVMS-TrackResidual-v0: *residual
UBVMS-Intervention-v0: *plain
UBVMS-InterventionResidual-v0: *residual
