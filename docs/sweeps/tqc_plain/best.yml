# Best trial 8 of study tqc_plain (mean return -987.5061; trained 300000 steps (--timesteps), not n_timesteps), written by agents.sweep: `python train.py --hyperparams best.yml` reads it as it is.
UBVMS-Station-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 1
  normalize:
    norm_obs: true
    norm_reward: false
  env_kwargs:
    action_mode: wrench
    reward_weights:
      pos: 100.0
      psi: 50.0
      effort: 1.0
      rate: 10.0
  learning_rate: 0.0007154582332304158
  buffer_size: 300000
  batch_size: 128
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.9587710853468333
  tau: 0.0044978070702463
  ent_coef: auto
  top_quantiles_to_drop_per_net: 4
  policy_kwargs:
    net_arch:
    - 128
    - 128
    n_critics: 2
    n_quantiles: 25
