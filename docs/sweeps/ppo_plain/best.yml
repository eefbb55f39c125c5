# Best trial 19 of study ppo_plain (mean return -3.5903; trained 1500000 steps (--timesteps), not n_timesteps), written by agents.sweep: `python train.py --hyperparams best.yml` reads it as it is.
UBVMS-Station-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize:
    norm_obs: true
    norm_reward: false
  env_kwargs:
    action_mode: wrench
  n_steps: 512
  batch_size: 512
  n_epochs: 7
  learning_rate: 0.0004955034985081896
  gamma: 0.9714942819510386
  gae_lambda: 0.9856188780107873
  clip_range: 0.19285353965755456
  ent_coef: 1.0384810181435783e-06
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -0.887624230289415
