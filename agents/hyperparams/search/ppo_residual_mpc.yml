# Search space of residual PPO on `dobc_mpc` (base: agents/hyperparams/ppo_residual_mpc.yml), for
#   python -m agents.sweep --study ppo_residual_mpc --algo ppo --residual dobc_mpc \
#     --hyperparams agents/hyperparams/ppo_residual_mpc.yml --space agents/hyperparams/search/ppo_residual_mpc.yml
# Narrower than ppo_residual.yml around the quiet settings: a residual that explores too loudly
# or learns too fast moves the expert off its score before it learns anything (docs/training.md).
learning_rate: {type: float, low: 2.0e-5, high: 3.0e-4, log: true}
gamma: {type: float, low: 0.97, high: 0.999}
clip_range: {type: float, low: 0.05, high: 0.25}
n_epochs: {type: int, low: 3, high: 10}
env_kwargs.residual_scale: {type: float, low: 0.05, high: 0.3}
policy_kwargs.log_std_init: {type: float, low: -3.5, high: -1.5}
