description: A smooth closed curve through 5 random waypoints in a 5 m x 4 m box at up to 0.25 m/s, under
  a Gauss-Markov current (test split).
suite: track_test
task: track
duration: 20.0
reference:
  type: waypoints
  count: 5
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
  - 0.1
  - 0.3
  sigma: 0.05
  tau: 20.0
