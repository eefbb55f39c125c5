description: A circle of radius [1.5, 2.5] m at [0.15, 0.25] m/s (heading along the path), start point
  drawn, under a Gauss-Markov current of random direction, mean speed [0.1, 0.3] m/s (test split).
suite: track_test
task: track
duration: 20.0
reference:
  type: circle
  radius:
  - 1.5
  - 2.5
  speed:
  - 0.15
  - 0.25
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
  - 0.1
  - 0.3
  sigma: 0.05
  tau: 20.0
