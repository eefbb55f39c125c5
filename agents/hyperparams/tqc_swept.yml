# TQC (sb3-contrib) with the TQC sweep's best trial (docs/sweeps/tqc_plain/: trial 8 of 14 at 300k
# steps, mean return -987.5 against the shipped tqc.yml's -2428.9 on the train suite's evaluation
# episodes), trained 750k steps: its evaluations still rose steeply at 300k, and 750k steps take
# about 17.5 min alone on the 2-core machine, inside the 20 minutes a seed is allowed.
# Cost x100 and no reward normalisation, as tqc.yml (docs/training.md, "Why plain SAC failed").
UBVMS-Station-v0:
  n_timesteps: 750000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs:
    action_mode: wrench
    reward_weights: {pos: 100.0, psi: 50.0, effort: 1.0, rate: 10.0}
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
  policy_kwargs: {net_arch: [128, 128], n_critics: 2, n_quantiles: 25}
