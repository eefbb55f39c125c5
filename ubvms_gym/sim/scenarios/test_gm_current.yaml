description: A Gauss-Markov current of random direction, mean speed [0.1, 0.3] m/s, std 0.05 m/s, correlation
  time 20 s (test split).
suite: test
disturbances:
- channel: kinematic
  type: gauss_markov
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  mean:
  - 0.1
  - 0.3
  sigma: 0.05
  tau: 20.0
