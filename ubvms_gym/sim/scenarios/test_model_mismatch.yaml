description: 'Model mismatch: true masses and damping perturbed by up to 25% from the nominal values the
  controllers use, under a Gauss-Markov current (test split).'
suite: test
plant_perturbation: 0.25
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
