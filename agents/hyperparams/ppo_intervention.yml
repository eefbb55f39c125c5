# Residual PPO on `dobc_mpc` for UBVMS-Intervention-v0 (station keeping while the arm reaches),
# trained on the intervention_train suite: the settings of ppo_track.yml (the track task's residual
# on the same expert, itself ppo_residual_mpc.yml's), unchanged but for the budget, so the three
# tasks' agents differ only in the task. The residual sees the arm's joints, rates and reach target
# (observation columns 15-23), which the expert ignores. Budget: 1M env steps per seed (ppo_track's
# 1.5M cut so three seeds train in about an hour on a shared, loaded machine: docs/intervention.md).
# RL Zoo layout, as agents/hyperparams/ppo.yml.
UBVMS-InterventionResidual-v0:
  n_timesteps: 1000000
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
