# Residual PPO on dobc_mpc_ripple (the ripple-cancelling gait) in flipper mode under the flapping model:
# the policy sees the fin phase (observe_phase) and moves each flipper's amplitude and bias only
# (residual_on: amplitude_bias), so the expert's timed phases stay its own. ppo_flipper.yml's residual
# settings otherwise. train.py only (RL Zoo does not know residual_on). The shipped seeds
# ppo_residual_ripple__s0..2 were trained from a copy of this file (their cards name its path).
UBVMS-StationResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: flipper, thrust_model: flapping, observe_phase: true, expert: dobc_mpc_ripple, residual_scale: 0.1, residual_on: amplitude_bias}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.5}
