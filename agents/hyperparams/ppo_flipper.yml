# PPO in flipper mode under the flapping thrust model: the policy sets each flipper's
# amplitude, frequency, phase and bias (16 actions). Plain: ppo.yml's settings with the track's
# env_kwargs and twice the steps (16 actions to learn, within the 30 min a seed may take here),
# started at full flapping with no bias (action_init: per flipper A = amp_max, f = freq_max, the
# inversion's ripple-cancelling phase pi i / 4, theta = 0), where the bias alone steers the thrust.
# Residual: ppo_residual_mpc.yml's settings on dobc_mpc's own flipper parameters (its wrench
# inverted through the flapping model), the 16-dim residual clipped onto them ("clip").
# RL Zoo's layout, as agents/hyperparams/ppo.yml.
# For train.py only: the plain entry's action_init (its initial mean action) is train.py's key,
# which RL Zoo passes on to the algorithm and SB3 refuses.
UBVMS-Station-v0:
  n_timesteps: 3000000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: flipper, thrust_model: flapping}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
  action_init: [1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.25, 0.0, 1.0, 1.0, 0.5, 0.0, 1.0, 1.0, 0.75, 0.0]

UBVMS-StationResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: flipper, thrust_model: flapping, expert: dobc_mpc, residual_scale: 0.1}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.5}
