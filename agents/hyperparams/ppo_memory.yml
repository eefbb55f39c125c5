# Plain PPO with memory (agents/memory.py): ppo.yml's settings, and the policy also sees the integral
# of the body-frame pose error and the last 2 observations and actions (docs/training.md, "Memory for
# plain agents"). train.py only: RL Zoo does not know the `memory` key.
UBVMS-Station-v0:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {action_mode: wrench}
  memory: {history: 2, integral: true}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
