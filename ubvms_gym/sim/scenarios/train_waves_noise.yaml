description: A Gauss-Markov current plus a matched wave-like surge/sway wrench and sensor noise on pose
  and velocity (train split).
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
- channel: matched
  type: sinusoid
  axis: uv
  direction:
  - -3.141592653589793
  - 3.141592653589793
  amplitude:
  - 2.0
  - 5.0
  frequency:
  - 0.1
  - 0.3
  phase:
  - -3.141592653589793
  - 3.141592653589793
- channel: matched
  type: sinusoid
  axis: r
  amplitude:
  - 0.5
  - 1.0
  frequency:
  - 0.1
  - 0.3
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
