description: Gerono's lemniscate of half-width [1.5, 2.0] m at a mean [0.15, 0.25] m/s, masses and damping
  perturbed by up to 25% from the nominal model, under a Gauss-Markov current (test split).
suite: track_test
task: track
duration: 20.0
reference:
  type: lemniscate
  size:
  - 1.5
  - 2.0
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
plant_perturbation: 0.25
