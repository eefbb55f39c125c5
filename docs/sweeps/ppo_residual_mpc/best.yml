# Best trial 4 of study ppo_residual_mpc (mean return -2.1058; trained 400000 steps (--timesteps), not n_timesteps), written by agents.sweep: `python train.py --hyperparams best.yml` reads it as it is.
UBVMS-StationResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize:
    norm_obs: true
    norm_reward: false
  env_kwargs:
    action_mode: wrench
    expert: dobc_mpc
    residual_scale: 0.07824603830403488
  n_steps: 512
  batch_size: 512
  n_epochs: 6
  learning_rate: 7.409780550688212e-05
  gamma: 0.9726579999337717
  gae_lambda: 0.95
  clip_range: 0.10663622478868127
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -3.3499169864974707
