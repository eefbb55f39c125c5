description: A Gauss-Markov current of random direction, mean speed [0.05, 0.25] m/s, std 0.05 m/s, correlation
  time 20 s (train split).
suite: train
disturbances:
- channel: kinematic
  type: gauss_markov
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  mean:
  - 0.05
  - 0.25
  sigma: 0.05
  tau: 20.0
