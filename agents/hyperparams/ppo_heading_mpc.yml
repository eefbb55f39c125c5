# Residual PPO on `dobc_mpc` in heading mode: the policy turns the expert's target
# heading by up to residual_scale = 0.8 rad (about 46 deg) instead of adding a wrench, so it can
# face a strong current (weathervane) where the flippers push hardest. The rest as
# ppo_residual_mpc.yml, except log_std_init -0.5 (std 0.6 of the [-1, 1] action, about 0.5 rad)
# so that the offset explores from the start. RL Zoo layout, as agents/hyperparams/ppo.yml.
UBVMS-StationResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench, expert: dobc_mpc, residual_on: heading, residual_scale: 0.8}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -0.5}
