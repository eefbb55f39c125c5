description: 5 minimum-jerk reaches of 1.2-2.5 s after pauses of 0.5-2 s under a Gauss-Markov current of random
  direction, mean speed 0.1-0.3 m/s (test split).
suite: intervention_test
task: intervention
duration: 20.0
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
manipulator:
  reaches: 5
  duration:
  - 1.2
  - 2.5
  pause:
  - 0.5
  - 2.0
