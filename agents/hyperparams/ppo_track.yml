# Residual PPO on `dobc_mpc` for UBVMS-Track-v0 (trajectory tracking), trained on the
# track_train suite: the settings of ppo_residual_mpc.yml (the station task's residual on the same
# expert: a small residual that starts quiet and learns slowly), unchanged, so the two tasks' agents
# differ only in the task. RL Zoo layout, as agents/hyperparams/ppo.yml.
UBVMS-TrackResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench, expert: dobc_mpc, residual_scale: 0.1}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.5}
