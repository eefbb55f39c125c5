description: A circle of radius [1.0, 3.0] m at [0.1, 0.3] m/s (heading along the path), start point drawn,
  under a Gauss-Markov current of random direction, mean speed [0.05, 0.25] m/s (train split).
suite: track_train
task: track
duration: 20.0
reference:
  type: circle
  radius:
  - 1.0
  - 3.0
  speed:
  - 0.1
  - 0.3
  phase:
  - -3.141592653589793
  - 3.141592653589793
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
