description: 4 minimum-jerk reaches of 1-3 s after pauses of 0.5-3 s, grasping a 0.5-2 kg payload (a 0.10 m
  sphere) at the end of one of them, under a Gauss-Markov current of mean 0.05-0.25 m/s (train split).
suite: intervention_train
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
  - 0.05
  - 0.25
  sigma: 0.05
  tau: 20.0
manipulator:
  reaches: 4
  duration:
  - 1.0
  - 3.0
  pause:
  - 0.5
  - 3.0
  payload_probability: 1.0
  payload_mass:
  - 0.5
  - 2.0
