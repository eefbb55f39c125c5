# PPO hyperparameters, RL Zoo layout: one entry per env id. n_envs is per train scenario (6 scenarios).
# No strings are evaluated: policy_kwargs is a mapping, activation_fn a name.
UBVMS-Station-v0: &plain
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}

UBVMS-StationResidual-v0: &residual
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench, expert: dobc_antsmc, residual_scale: 0.3}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}

# The track and intervention tasks' ids, with the station's settings (so RL Zoo, which reads this
# file by env id, trains every id that trains; the shipped track and intervention agents were
# trained with their own files, ppo_track.yml and ppo_intervention.yml).
UBVMS-Track-v0: *plain
UBVMS-TrackResidual-v0: *residual
UBVMS-Intervention-v0: *plain
UBVMS-InterventionResidual-v0: *residual
