# RecurrentPPO (sb3-contrib) hyperparameters, RL Zoo layout: plain ppo.yml's settings, with the actor
# and the critic each reading the observation through an LSTM of 64 units (its memory: the state
# carried across an episode's steps, cleared at its start). n_envs is per train scenario (6
# scenarios). Residual ids are absent: a residual is trained with a feed-forward algorithm.
# Minibatches of 2048 steps, not PPO's 512: the LSTM's back-propagation through its padded sequences
# costs per minibatch; 12,288 steps with 10 epochs took 43 s at 512 and 14 s at 2048, back to back
# beside the same two other jobs (docs/training.md, "Recurrent PPO").
UBVMS-Station-v0: &plain
  n_timesteps: 1000000
  policy: MlpLstmPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench}
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0, lstm_hidden_size: 64, n_lstm_layers: 1}

UBVMS-Track-v0: *plain
UBVMS-Intervention-v0: *plain
