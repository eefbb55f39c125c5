# Search space of residual PPO (UBVMS-StationResidual-v0) for `python -m agents.sweep --algo ppo --residual`.
# One range per hyperparameter: {type: float|int, low, high, log} or {type: categorical, choices}.
# Names are PPO constructor arguments, train.py's meta keys (n_envs, n_timesteps, normalize) or
# env_kwargs.<key> / policy_kwargs.<key>; everything not listed comes from the base file
# (agents/hyperparams/ppo.yml, or --hyperparams). Floats need a dot in YAML: 1.0e-5, not 1e-5.
learning_rate: {type: float, low: 1.0e-5, high: 1.0e-3, log: true}
gamma: {type: float, low: 0.95, high: 0.999}
gae_lambda: {type: float, low: 0.8, high: 0.99}
clip_range: {type: float, low: 0.1, high: 0.3}
ent_coef: {type: float, low: 1.0e-6, high: 1.0e-2, log: true}
n_epochs: {type: int, low: 3, high: 20}
env_kwargs.residual_scale: {type: float, low: 0.1, high: 0.5}
policy_kwargs.log_std_init: {type: float, low: -3.0, high: 0.0}
