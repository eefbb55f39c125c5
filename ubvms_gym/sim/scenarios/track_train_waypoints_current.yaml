description: A smooth closed curve through 4 random waypoints in a 5 m x 4 m box at up to 0.25 m/s, under
  a Gauss-Markov current (train split).
suite: track_train
task: track
duration: 20.0
reference:
  type: waypoints
  count: 4
  box:
  - - -2.5
    - 2.5
  - - -2.0
    - 2.0
  speed: 0.25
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
