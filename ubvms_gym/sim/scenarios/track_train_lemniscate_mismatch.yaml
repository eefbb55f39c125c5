description: Gerono's lemniscate of half-width [1.0, 2.5] m at a mean [0.1, 0.3] m/s, masses and damping
  perturbed by up to 25% from the nominal model, under a Gauss-Markov current (train split).
suite: track_train
task: track
duration: 20.0
reference:
  type: lemniscate
  size:
  - 1.0
  - 2.5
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
plant_perturbation: 0.25
