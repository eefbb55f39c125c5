# Search space of RecurrentPPO (UBVMS-Station-v0) for `python -m agents.sweep --algo recurrent_ppo`:
# PPO's (ppo.yml) and the LSTM's width; layout as in ppo_residual.yml.
learning_rate: {type: float, low: 1.0e-5, high: 1.0e-3, log: true}
gamma: {type: float, low: 0.95, high: 0.999}
gae_lambda: {type: float, low: 0.8, high: 0.99}
clip_range: {type: float, low: 0.1, high: 0.3}
ent_coef: {type: float, low: 1.0e-6, high: 1.0e-2, log: true}
n_epochs: {type: int, low: 3, high: 20}
policy_kwargs.log_std_init: {type: float, low: -3.0, high: 0.0}
policy_kwargs.lstm_hidden_size: {type: categorical, choices: [32, 64, 128]}
