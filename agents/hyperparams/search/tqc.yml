# Search space of TQC (UBVMS-Station-v0) for `python -m agents.sweep --algo tqc`; layout as in ppo_residual.yml.
learning_rate: {type: float, low: 1.0e-5, high: 1.0e-3, log: true}
gamma: {type: float, low: 0.95, high: 0.999}
tau: {type: float, low: 0.001, high: 0.05, log: true}
batch_size: {type: categorical, choices: [128, 256, 512]}
train_freq: {type: categorical, choices: [1, 4, 8]}
top_quantiles_to_drop_per_net: {type: int, low: 0, high: 5}
