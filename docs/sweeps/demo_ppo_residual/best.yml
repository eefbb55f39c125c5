# Best trial 3 of study demo_ppo_residual (mean return -3.2307), written by agents.sweep: `python train.py --hyperparams best.yml` reads it as it is.
UBVMS-StationResidual-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize:
    norm_obs: true
    norm_reward: false
  env_kwargs:
    action_mode: wrench
    expert: dobc_antsmc
    residual_scale: 0.24121228830967378
  n_steps: 512
  batch_size: 512
  n_epochs: 4
  learning_rate: 4.6951359071708854e-05
  gamma: 0.979538394340181
  gae_lambda: 0.8986018966288543
  clip_range: 0.12392226616407205
  ent_coef: 0.0004754975821314929
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -2.2159700367599466
