# ppo_residual_mpc.yml made louder: three times the residual's scale, a larger initial noise
# (log_std_init -1.5 against -2.5) and three times the learning rate. Not shipped: the learning
# curves of docs/learning.md ("Why residuals lose against their experts") compare it with the quiet file.
UBVMS-StationResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench, expert: dobc_mpc, residual_scale: 0.3}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
