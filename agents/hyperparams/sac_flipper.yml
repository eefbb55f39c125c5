# SAC in flipper mode under the flapping thrust model, 16 actions. Plain: sac.yml's
# settings with the track's env_kwargs, 400k steps (about 15 min here), started near full flapping
# with no bias as ppo_flipper.yml's (0.9, inside tanh's range: A = 0.95 amp_max, f = 1.9 Hz). Residual: sac.yml's residual
# settings on dobc_mpc's flipper parameters with a residual of 0.1 (as ppo_flipper.yml's) and the
# target entropy at 2 x the action dimension, as sac.yml's residual has for its 3 (-6).
# RL Zoo's layout, as agents/hyperparams/sac.yml.
# For train.py only: the plain entry's action_init (its initial mean action) is train.py's key,
# which RL Zoo passes on to the algorithm and SB3 refuses.
UBVMS-Station-v0:
  n_timesteps: 400000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {action_mode: flipper, thrust_model: flapping}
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
  action_init: [0.9, 0.9, 0.0, 0.0, 0.9, 0.9, 0.25, 0.0, 0.9, 0.9, 0.5, 0.0, 0.9, 0.9, 0.75, 0.0]

UBVMS-StationResidual-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {action_mode: flipper, thrust_model: flapping, expert: dobc_mpc, residual_scale: 0.1}
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  target_entropy: -32.0
  policy_kwargs: {net_arch: [128, 128]}
