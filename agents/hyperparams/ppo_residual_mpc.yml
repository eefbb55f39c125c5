# Residual PPO on `dobc_mpc` (the strongest classical entrant), the base of the residual sweep
# (docs/sweeps/ppo_residual_mpc/): a small residual (scale 0.1) that starts quiet (log_std_init -2.5)
# and learns slowly (3e-4 -> 1e-4), the settings that held the expert's train-suite score in
# development runs that were not recorded. RL Zoo layout, as agents/hyperparams/ppo.yml.
UBVMS-StationResidual-v0:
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
