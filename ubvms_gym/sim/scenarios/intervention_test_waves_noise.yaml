description: 5 minimum-jerk reaches of 1.2-2.5 s after pauses of 0.5-2 s, a payload half the time, under a
  Gauss-Markov current, a matched wave-like wrench and sensor noise on pose and velocity (test split).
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
- channel: matched
  type: sinusoid
  axis: uv
  direction:
  - -3.141592653589793
  - 3.141592653589793
  amplitude: 4.0
  frequency: 0.2
  phase:
  - -3.141592653589793
  - 3.141592653589793
- channel: matched
  type: sinusoid
  axis: r
  amplitude: 0.8
  frequency: 0.25
  phase:
  - -3.141592653589793
  - 3.141592653589793
- channel: observation
  type: white_noise
  axis: x
  sigma: 0.01
- channel: observation
  type: white_noise
  axis: y
  sigma: 0.01
- channel: observation
  type: white_noise
  axis: psi
  sigma: 0.005
- channel: observation
  type: white_noise
  axis: u
  sigma: 0.005
- channel: observation
  type: white_noise
  axis: v
  sigma: 0.005
- channel: observation
  type: white_noise
  axis: r
  sigma: 0.005
manipulator:
  reaches: 5
  duration:
  - 1.2
  - 2.5
  pause:
  - 0.5
  - 2.0
  payload_probability: 0.5
  payload_mass:
  - 1.0
  - 2.0
