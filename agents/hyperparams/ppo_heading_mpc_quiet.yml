# As ppo_heading_mpc.yml (residual PPO on `dobc_mpc` in heading mode, scale 0.8 rad), but with a
# quieter exploration: log_std_init -1.5 (std 0.22 of the [-1, 1] action, about 0.18 rad) instead
# of -0.5 (about 0.5 rad). The offset's noise is drawn afresh every 0.05 s step and the expert
# follows its target heading stiffly, so at -0.5 the exploration itself cost heading error in every
# scenario and the policy drifted below the expert (docs/training.md, "Heading residual").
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
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
